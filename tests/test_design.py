"""Controller design against Appendix D: LQR gain, closed-loop poles, observer."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import expm

import flight_computer.lqr_design as design_module
from config import load_config
from flight_computer.errors import DesignError
from flight_computer.lqr_design import check_stabilizable, design_controller, lqr_gain
from flight_computer.observer import partition, transformation
from flight_computer.observer_design import build_observer
from scripts.cli.main import main as rig_main

#: Appendix D's FR (u = F x, scaled units, deviations from trim; ERRATA 13).
APPENDIX_D_FR = np.array([
    [-0.60, -3.16, 7.81, 2.59, 0.24, -2.20, 7.22],
    [0.05, 0.09, 0.05, 0.04, -0.09, 0.05, 0.31],
    [0.20, 6.14, -0.56, -0.07, 0.05, 3.39, 0.87],
])  # fmt: skip
#: Appendix D's RR +- j RI.
APPENDIX_D_POLES = np.array([
    -2.62 + 0.38j, -2.62 - 0.38j, -1.18 + 1.88j, -1.18 - 1.88j, -0.57 + 0.49j, -0.57 - 0.49j,
    -0.01 + 0.0j,
])  # fmt: skip
THESIS_K = np.array([[72.49, -0.74, 0, 0, 0], [0.079, 98.99, 0, 0, 0]])


@pytest.fixture(scope="module")
def design(cfg):
    return design_controller(cfg)


def _match_poles(actual, expected):
    """Greedy nearest matching; returns the largest distance."""
    remaining = list(actual)
    worst = 0.0
    for target in expected:
        distances = [abs(p - target) for p in remaining]
        worst = max(worst, min(distances))
        remaining.pop(int(np.argmin(distances)))
    return worst


def test_gain_reproduces_appendix_d_fr(design):
    assert design.F.shape == (3, 7)
    assert np.max(np.abs(design.F - APPENDIX_D_FR)) <= 0.015


def test_closed_loop_poles_reproduce_appendix_d(design):
    assert _match_poles(design.closed_loop_poles, APPENDIX_D_POLES) <= 0.01
    assert np.allclose(
        np.sort_complex(np.linalg.eigvals(design.A_s + design.B_s @ design.F)),
        np.sort_complex(design.closed_loop_poles),
    )


def test_design_records_trim_weights_and_scaling(design):
    assert design.mode == "continuous" and design.sample_time_s is None
    assert np.allclose(np.diag(design.Q), np.array([0.05, 1.2, 0.05, 0.1, 0.25, 2.5, 2.5]) ** 2)
    assert np.allclose(np.diag(design.R), [0.1, 1 / 0.14, 0.5])
    assert np.allclose(design.scale, [1, 100, 1, 1, 100, 100, 1])
    assert design.trim_u[0] == pytest.approx(2.23, abs=0.01)
    assert design.trim_u[1] == pytest.approx(0.482, abs=0.001)
    assert design.trim_u[2] == pytest.approx(0.275, abs=0.001)
    with pytest.raises(ValueError):
        design.F[0, 0] = 1.0  # read-only arrays


def test_transformation_is_section_3_2_permutation():
    t = transformation()
    x = np.arange(7.0)  # alpha, V, theta, q, H, x6, x7
    assert np.array_equal(t @ x, [1, 2, 4, 5, 6, 0, 3])
    assert np.array_equal(t.T @ t, np.eye(7))


def test_thesis_observer_gain_and_eig_g1(design):
    obs = design.observer
    assert np.array_equal(obs.K, THESIS_K)
    g1 = obs.A22 - obs.K @ obs.A12
    assert np.allclose(obs.G1, g1)
    assert np.allclose(obs.G2, obs.A21 - obs.K @ obs.A11 + g1 @ obs.K)
    assert np.allclose(obs.G3, obs.B2 - obs.K @ obs.B1)
    poles = np.sort(np.linalg.eigvals(g1).real)
    assert np.allclose(np.sort(obs.poles.real), poles)
    assert poles == pytest.approx([-99.99, -13.06], abs=0.01)


def test_observer_error_obeys_g1(design):
    """Continuous plant + observer, any u: e(t) = z2_hat - z2 = expm(G1 t) e(0)."""
    obs = design.observer
    a, b, t = design.A_s, design.B_s, obs.T
    c1, c2 = t[:5], t[5:]  # y = z1 = c1 x, z2 = c2 x
    # augmented state [x (7), w (2), u (3)], u constant
    big = np.zeros((12, 12))
    big[:7, :7], big[:7, 9:] = a, b
    big[7:9, :7] = obs.G2 @ c1
    big[7:9, 7:9] = obs.G1
    big[7:9, 9:] = obs.G3
    rng = np.random.default_rng(3)
    x0, u = rng.normal(size=7) * 0.05, rng.normal(size=3) * 0.02
    e0 = np.array([0.03, -0.2])
    w0 = c2 @ x0 + e0 - obs.K @ c1 @ x0
    s0 = np.concatenate([x0, w0, u])
    for time in (0.01, 0.05, 0.2, 1.0):
        s = expm(big * time) @ s0
        x, w = s[:7], s[7:9]
        error = w + obs.K @ c1 @ x - c2 @ x
        assert np.allclose(error, expm(obs.G1 * time) @ e0, atol=1e-9)


def test_riccati_and_place_observers():
    placed = design_controller(load_config(overrides=["controller.observer.gain=place",
                                                      "controller.observer.poles=[-20, -60]"]))
    assert np.allclose(np.sort(placed.observer.poles.real), [-60, -20])
    ric = design_controller(load_config(overrides=["controller.observer.gain=riccati"]))
    assert np.all(ric.observer.poles.real < 0)
    assert ric.observer.K.shape == (2, 5)


def test_discrete_design_is_stable_and_tends_to_continuous(design):
    cfg = load_config(overrides=["controller.design=discrete"])
    d = design_controller(cfg, 0.05)
    assert d.mode == "discrete" and d.sample_time_s == 0.05
    assert np.all(np.abs(d.closed_loop_poles) < 1)
    assert np.allclose(np.linalg.eigvals(d.observer.G1), d.observer.poles)
    # discrete observer: thesis poles mapped to z = exp(s T)
    assert np.allclose(np.sort(d.observer.poles.real),
                       np.sort(np.exp(design.observer.poles.real * 0.05)), atol=1e-9)
    fine = design_controller(cfg, 0.001)
    assert np.max(np.abs(fine.F - design.F)) < 0.05


def test_discrete_observer_error_obeys_g1():
    d = design_controller(load_config(overrides=["controller.design=discrete"]), 0.05)
    obs = d.observer
    c1, c2 = obs.T[:5], obs.T[5:]
    rng = np.random.default_rng(5)
    x = rng.normal(size=7) * 0.05
    e = np.array([0.05, 0.1])
    w = c2 @ x + e - obs.K @ c1 @ x
    for _ in range(5):
        u = rng.normal(size=3) * 0.02
        x, w = d.A_design @ x + d.B_design @ u, obs.G1 @ w + obs.G2 @ c1 @ x + obs.G3 @ u
        e = obs.G1 @ e
        assert np.allclose(w + obs.K @ c1 @ x - c2 @ x, e, atol=1e-12)


def test_uncontrollable_model_refused(design):
    throttle_only = np.zeros_like(design.B_s)
    throttle_only[:, 2] = design.B_s[:, 2]
    with pytest.raises(DesignError, match="cannot be stabilized"):
        lqr_gain(design.A_s, throttle_only, design.Q, design.R)
    with pytest.raises(DesignError, match="uncontrollable"):
        check_stabilizable(design.A_s, np.zeros_like(design.B_s))


def test_design_controller_refuses_uncontrollable_aircraft(cfg, monkeypatch):
    """A plant whose elevator and flap do nothing: design_controller names the failing step."""
    real = design_module.design_model

    def no_surfaces(x, u, params, **kwargs):
        a, b = real(x, u, params, **kwargs)
        b = b.copy()
        b[:, :2] = 0.0
        return a, b

    monkeypatch.setattr(design_module, "design_model", no_surfaces)
    with pytest.raises(DesignError, match="LQR design"):
        design_controller(cfg)


def test_unstable_observer_refused(design):
    with pytest.raises(DesignError, match="eig\\(G1\\)"):
        build_observer(design.A_s, design.B_s, -THESIS_K)


def test_observer_partition_matches_appendix_a(design):
    parts = partition(design.A_s, design.B_s)
    # A12 rows V, theta, H, x6, x7; columns alpha, q
    assert parts["A12"][1, 1] == 1.0  # theta_dot = q
    assert parts["A12"][0, 0] == pytest.approx(0.14, abs=0.005)
    assert parts["A12"][2, 0] == pytest.approx(-1.91, abs=0.005)
    assert np.allclose(parts["A12"][3:], 0.0)


def test_rig_design_json(capsys):
    assert rig_main(["design", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.max(np.abs(np.array(out["F"]) - APPENDIX_D_FR)) <= 0.015
    poles = np.array([complex(re, im) for re, im in out["closed_loop_poles"]])
    assert _match_poles(poles, APPENDIX_D_POLES) <= 0.01
    assert set(out["observer"]) >= {"K", "poles", "G1", "G2", "G3"}
    assert np.allclose(out["observer"]["K"], THESIS_K)


def test_rig_design_table(capsys):
    assert rig_main(["design"]) == 0
    text = capsys.readouterr().out
    assert "F (Appendix D's FR)" in text and "eig(G1)" in text


def test_design_round_trips_through_json(design):
    from flight_computer.design_result import design_from_dict, design_to_dict

    again = design_from_dict(json.loads(json.dumps(design_to_dict(design))))
    assert np.array_equal(again.F, design.F) and again.mode == design.mode
    assert np.allclose(again.closed_loop_poles, design.closed_loop_poles)
    assert np.allclose(again.observer.poles, design.observer.poles)
    assert np.array_equal(again.observer.G2, design.observer.G2)


def test_rig_design_save_writes_the_stored_design(tmp_path, capsys):
    from flight_computer.design_result import design_from_dict

    path = tmp_path / "design.json"
    overrides = ["--set", "controller.design=discrete"]
    assert rig_main(["design", "--save", str(path), "--sample-time", "0.04", "--json",
                     *overrides]) == 0
    out = json.loads(capsys.readouterr().out)  # --json: stdout stays pure JSON
    document = json.loads(path.read_text())
    assert document["format"] == "hilrig-controller-design"
    assert document["sample_time_s"] == 0.04 and document["law"]["sample_time_s"] == 0.04
    assert document["inputs"]["controller"]["law"]["sample_time_s"] == 0.04
    stored = design_from_dict(document["design"])
    assert stored.sample_time_s == 0.04
    assert np.array_equal(stored.F, np.array(out["F"]))
