"""The sampled control law: hand-computed steps, saturation, discretizations, delay."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm

from config import load_config
from config.controller_schema import LawSettings
from config.errors import ConfigError
from flight_computer.continuous import ContinuousController
from flight_computer.discretize import discretize, zoh, zoh_delayed
from flight_computer.errors import DesignError
from flight_computer.factory import build_law
from flight_computer.law import ControlLaw, Measurement, Setpoint
from flight_computer.lqr_design import design_controller

T = 0.05


@pytest.fixture(scope="module")
def design(cfg):
    return design_controller(cfg)


def _law(design, **settings) -> ControlLaw:
    return ControlLaw(design, LawSettings(**settings))


def _measure(design, dv=0.0, dtheta=0.0, dh=0.0, dalpha=None, dq=None) -> Measurement:
    x = design.trim_x
    return Measurement(
        V=x[1] + dv, theta=x[2] + dtheta, H=x[4] + dh,
        alpha=None if dalpha is None else x[0] + dalpha, q=None if dq is None else x[3] + dq,
    )  # fmt: skip


def _u(cmd, design) -> np.ndarray:
    return np.array([cmd.elevator_rad, cmd.flap_rad, cmd.throttle - design.trim_u[2]])


def test_hand_computed_observer_step(design):
    """Euler observer, euler integrators: two steps computed from the design's matrices."""
    law = _law(design, sample_time_s=T, observer_discretization="euler")
    obs, f = design.observer, design.F
    s = np.zeros(2)
    w = None
    for dv, dth, dh in [(2.0, 0.01, 5.0), (1.5, 0.008, 4.0)]:
        cmd = law.step(_measure(design, dv, dth, dh))
        z1 = np.array([dv / 100, dth, dh / 100, s[0], s[1]])
        if w is None:  # the first step starts the observer at trim alpha, q
            w = -obs.K @ z1
        z2 = w + obs.K @ z1
        x_hat = np.array([z2[0], z1[0], z1[1], z2[1], z1[2], z1[3], z1[4]])
        u = f @ x_hat
        assert np.allclose(_u(cmd, design), u, atol=1e-12)
        assert cmd.state.alpha_hat == pytest.approx(design.trim_x[0] + z2[0])
        assert cmd.state.q_hat == pytest.approx(z2[1])
        assert np.allclose(cmd.state.w2, w)
        assert cmd.state.x6 == pytest.approx(100 * s[0]) and cmd.state.x7 == pytest.approx(s[1])
        w = w + T * (obs.G1 @ w + obs.G2 @ z1 + obs.G3 @ u)
        s = s + T * np.array([dv / 100, dth])
        assert not cmd.saturated
    assert np.allclose(law.state_vector(), np.concatenate([s, w]))


def test_full_state_step_is_f_times_scaled_state(design):
    law = _law(design, sample_time_s=T, measurement="full_state")
    cmd = law.step(_measure(design, 3.0, -0.02, 10.0, dalpha=0.01, dq=0.03))
    x_s = np.array([0.01, 0.03, -0.02, 0.03, 0.10, 0.0, 0.0])
    assert np.allclose(_u(cmd, design), design.F @ x_s, atol=1e-12)
    assert cmd.state.w2 is None and cmd.state.q_hat == pytest.approx(0.03)
    with pytest.raises(ConfigError, match="full_state"):
        law.step(_measure(design, 1.0))


def test_trim_measurement_gives_trim_command(design):
    law = _law(design)
    cmd = law.step(_measure(design), Setpoint())
    assert cmd.elevator_rad == 0.0 and cmd.flap_rad == 0.0
    assert cmd.throttle == pytest.approx(design.trim_u[2])


def test_saturation_flags_and_clipping(design):
    limits = {"elevator_dev_rad": [-0.1, 0.1], "flap_dev_rad": [-0.5, 0.5], "throttle": [0.0, 1.0]}
    law = _law(design, limits=limits)
    low = np.array([-0.1, -0.5, -design.trim_u[2]])
    high = np.array([0.1, 0.5, 1.0 - design.trim_u[2]])
    names = ("elevator_rad", "flap_rad", "throttle")
    for dv in (-60.0, 60.0, 0.5):
        m = _measure(design, dv=dv)
        law.reset(m)
        cmd = law.step(m)
        st = cmd.state  # raw command F x_hat from the law's own estimate
        x_hat = np.array([st.alpha_hat - design.trim_x[0], dv / 100, 0, st.q_hat, 0, 0, 0])
        raw = design.F @ x_hat
        expected = {n for n, r, lo, hi in zip(names, raw, low, high, strict=True)
                    if not lo <= r <= hi}
        assert cmd.saturated == frozenset(expected)
        assert np.allclose(_u(cmd, design), np.clip(raw, low, high))
    assert {"elevator_rad", "throttle"} <= law.step(_measure(design, dv=-60.0)).saturated
    law.reset()
    assert not law.step(_measure(design, dv=0.5)).saturated


@pytest.mark.parametrize("method", ["zoh", "euler", "tustin"])
def test_observer_discretizations(design, method):
    """The law's observer transition is the chosen discretization of G1 (inputs held)."""
    g1 = design.observer.G1
    eye = np.eye(2)
    expected = {
        "zoh": expm(g1 * T),
        "euler": eye + g1 * T,
        "tustin": np.linalg.solve(eye - g1 * T / 2, eye + g1 * T / 2),
    }[method]
    phi, gamma = discretize(g1, np.eye(2), T, method)
    assert np.allclose(phi, expected)
    law = _law(design, sample_time_s=T, observer_discretization=method)
    # with trim measurements, w evolves by phi + Gamma G3 (F x_hat from w)
    lin = law.linear_model()
    obs = design.observer
    fw = design.F @ obs.T.T @ np.vstack([np.zeros((5, 2)), eye])
    assert np.allclose(lin.A[2:4, 2:4], phi + gamma @ obs.G3 @ fw)
    w0 = np.array([0.02, -0.01])
    law.set_state_vector(np.concatenate([np.zeros(2), w0]))
    law.step(_measure(design))
    assert np.allclose(law.state_vector()[2:4], (phi + gamma @ obs.G3 @ fw) @ w0)


@pytest.mark.parametrize("method", ["zoh", "euler", "tustin"])
def test_sampled_law_approaches_continuous_controller(design, method):
    """At small T each discretization tracks the continuous controller with the same inputs."""
    h = 1e-3
    law = _law(design, sample_time_s=h, observer_discretization=method)
    ctrl = ContinuousController(design, LawSettings())
    c = ctrl.initial_state()
    for k in range(200):
        m = _measure(design, 2.0 * np.sin(3 * k * h), 0.01 * np.cos(2 * k * h), 3.0)
        cmd_d = law.step(m)
        cmd_c = ctrl.output(c, m)
        c = c + h * ctrl.derivatives(c, m, command=cmd_c)  # explicit Euler of the reference
    assert np.allclose(_u(cmd_d, design), _u(cmd_c, design), atol=5e-3)


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"observer_discretization": "tustin", "integrator_discretization": "trapezoid"},
        {"integrator_discretization": "backward_euler", "delay_one_sample": True},
        {"measurement": "full_state", "integrator_discretization": "trapezoid"},
        {"measurement": "full_state", "delay_one_sample": True},
    ],
)
def test_linear_model_matches_step(design, settings):
    """linear_model() is the step itself: simulate both from the same state and inputs."""
    law = _law(design, sample_time_s=T, **settings)
    lin = law.linear_model()
    rng = np.random.default_rng(11)
    xi = rng.normal(size=lin.A.shape[0]) * 1e-5
    law.set_state_vector(xi)
    for _ in range(6):
        dx = rng.normal(size=5) * np.array([2e-5, 3e-3, 2e-5, 3e-5, 5e-3])
        m_phys = dx[list(lin.measured)]
        kw = {"dalpha": dx[0], "dq": dx[3]} if len(lin.measured) == 5 else {}
        cmd = law.step(_measure(design, dx[1], dx[2], dx[4], **kw))
        u = lin.C @ xi + lin.D @ m_phys
        xi = lin.A @ xi + lin.B @ m_phys
        assert np.allclose(_u(cmd, design), u, atol=1e-14)
        assert np.allclose(law.state_vector(), xi, atol=1e-14)


def test_delay_one_sample_returns_previous_command(design):
    now = _law(design, sample_time_s=T)
    late = _law(design, sample_time_s=T, delay_one_sample=True)
    m = _measure(design, 4.0, 0.02, 3.0)
    first = late.step(m)
    assert _u(first, design) == pytest.approx(np.zeros(3))  # trim until a command exists
    expected = now.step(m)
    second = late.step(m)
    assert np.allclose(_u(second, design), _u(expected, design))


def test_fractional_delay_is_reported_not_applied(design):
    plain = _law(design, sample_time_s=T)
    delayed = _law(design, sample_time_s=T, computation_delay_s=0.01)
    assert delayed.computation_delay_s == 0.01
    m = _measure(design, 4.0, 0.02, 3.0)
    assert _u(delayed.step(m), design) == pytest.approx(_u(plain.step(m), design))


def test_delay_must_be_below_sample_time():
    with pytest.raises(ConfigError, match="computation_delay_s"):
        load_config(overrides=["controller.law.computation_delay_s=0.05"])


@pytest.mark.parametrize("method,used_first", [("euler", 0.0), ("backward_euler", 1.0),
                                               ("trapezoid", 0.5)])
def test_integrator_discretizations(design, method, used_first):
    law = _law(design, sample_time_s=T, measurement="full_state", integrator_discretization=method)
    m = _measure(design, 10.0, 0.0, 0.0, dalpha=0.0, dq=0.0)
    first = law.step(m)
    assert first.state.x6 == pytest.approx(used_first * T * 10.0)
    second = law.step(m)
    assert second.state.x6 == pytest.approx((used_first + 1.0) * T * 10.0)


def test_setpoint_is_tracked_on_the_linear_plant(design):
    """Closed loop on the ZOH linear plant: V -> V_ref, theta -> theta_ref."""
    law = _law(design, sample_time_s=T)
    phi, gamma = zoh(design.A_plant, design.B_plant, T)
    x = np.zeros(5)
    sp = Setpoint(V_ref=design.trim_x[1] - 5.0, theta_ref=design.trim_x[2] + 0.02)
    for _ in range(int(120 / T)):
        cmd = law.step(_measure(design, x[1], x[2], x[4]), sp)
        x = phi @ x + gamma @ _u(cmd, design)
    assert x[1] == pytest.approx(-5.0, abs=0.05)
    assert x[2] == pytest.approx(0.02, abs=1e-3)
    assert cmd.state.alpha_hat - design.trim_x[0] == pytest.approx(x[0], abs=1e-3)


def test_reset_starts_observer_at_measured_alpha_q(design):
    law = _law(design)
    m = _measure(design, 1.0, 0.01, 2.0, dalpha=0.02, dq=-0.01)
    law.reset(m)
    cmd = law.step(m)
    assert cmd.state.alpha_hat == pytest.approx(design.trim_x[0] + 0.02)
    assert cmd.state.q_hat == pytest.approx(-0.01)


def test_discrete_design_needs_matching_sample_time():
    cfg = load_config(overrides=["controller.design=discrete"])
    d = design_controller(cfg, 0.05)
    with pytest.raises(DesignError, match="redesign"):
        ControlLaw(d, LawSettings(sample_time_s=0.04))
    law = build_law(cfg, 0.04)
    assert law.design.sample_time_s == 0.04


def test_delayed_zoh_splits_the_hold():
    a = np.array([[0.0, 1.0], [-2.0, -0.5]])
    b = np.array([[0.0], [1.0]])
    phi, g0, g1 = zoh_delayed(a, b, 0.1, 0.03)
    full_phi, full_g = zoh(a, b, 0.1)
    assert np.allclose(phi, full_phi) and np.allclose(g0 + g1, full_g)
    _, g0_zero, g1_zero = zoh_delayed(a, b, 0.1, 0.0)
    assert np.allclose(g0_zero, full_g) and np.allclose(g1_zero, 0.0)


def test_law_module_does_not_import_plant():
    code = (
        "import sys, flight_computer.law, flight_computer.continuous;"
        "bad = [m for m in sys.modules if m.startswith('plant_sim')];"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
