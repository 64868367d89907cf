"""The control law never emits a non-finite command, whatever it is fed.

A step fed NaN, inf or overflowing values returns the last good command flagged ``held`` and
leaves the law's state untouched, so the steps around it are exactly those of a law that never
saw it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from config.controller_schema import LawSettings
from flight_computer.law import ControlLaw, Measurement, Setpoint
from flight_computer.lqr_design import design_controller

SETTINGS = {
    "observer": {},
    "observer_delay_trapezoid": {"delay_one_sample": True, "integrator_discretization":
                                 "trapezoid"},
    "full_state": {"measurement": "full_state"},
}
WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e200, -1e155]),
)


@pytest.fixture(scope="module")
def design(cfg):
    return design_controller(cfg)


def _near(center: float, spread: float) -> st.SearchStrategy:
    return st.floats(center - spread, center + spread)


def _sample(design, wild_fraction_ok: bool) -> st.SearchStrategy:
    """(Measurement, Setpoint or None) near trim, each value possibly wild."""
    x = design.trim_x

    def value(center, spread):
        near = _near(center, spread)
        return st.one_of(near, WILD) if wild_fraction_ok else near

    measurement = st.builds(
        Measurement, V=value(x[1], 50.0), theta=value(x[2], 0.3), H=value(x[4], 500.0),
        alpha=value(x[0], 0.2), q=value(x[3], 0.5),
    )  # fmt: skip
    setpoint = st.one_of(
        st.none(), st.builds(Setpoint, V_ref=value(x[1], 30.0), theta_ref=value(x[2], 0.2))
    )
    return st.tuples(measurement, setpoint)


def _law(design, mode: str) -> ControlLaw:
    return ControlLaw(design, LawSettings(sample_time_s=0.05, **SETTINGS[mode]))


def _figures(cmd) -> list[float]:
    state = cmd.state
    w2 = [] if state.w2 is None else list(state.w2)
    return [cmd.elevator_rad, cmd.flap_rad, cmd.throttle, state.x6, state.x7,
            state.alpha_hat, state.q_hat, *w2]  # fmt: skip


def _samples(design, wild: bool) -> st.SearchStrategy:
    return st.lists(_sample(design, wild), min_size=1, max_size=12)


@pytest.mark.parametrize("mode", list(SETTINGS))
def test_no_non_finite_command_and_held_steps_leave_no_trace(design, mode):
    @settings(max_examples=150, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(samples=_samples(design, wild=True))
    def check(samples):
        fed, clean = _law(design, mode), _law(design, mode)
        last_good, held = None, 0
        with np.errstate(all="ignore"):
            for measurement, setpoint in samples:
                cmd = fed.step(measurement, setpoint)
                assert all(math.isfinite(v) for v in _figures(cmd)), (measurement, setpoint, cmd)
                if cmd.held:
                    held += 1
                    if last_good is not None:
                        assert _figures(cmd) == _figures(last_good)
                    else:  # trim: no deviation, trim throttle
                        assert (cmd.elevator_rad, cmd.flap_rad) == (0.0, 0.0)
                        assert cmd.throttle == pytest.approx(design.trim_u[2])
                    continue
                # a step after held ones is exactly the step of a law that never saw them
                reference = clean.step(measurement, setpoint)
                assert _figures(cmd) == _figures(reference)
                assert cmd.saturated == reference.saturated
                last_good = cmd
        assert fed.held_steps == held

    check()


@pytest.mark.parametrize("mode", list(SETTINGS))
def test_moderate_finite_input_is_never_held(design, mode):
    @settings(max_examples=60, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(samples=_samples(design, wild=False))
    def check(samples):
        law = _law(design, mode)
        for measurement, setpoint in samples:
            assert not law.step(measurement, setpoint).held
        assert law.held_steps == 0

    check()


def test_nan_measurement_holds_the_last_command_and_recovers(design):
    """Concrete case: before the fix a NaN altitude gave a NaN command and poisoned the
    state, so every later command was NaN too."""
    x = design.trim_x
    law, clean = _law(design, "observer"), _law(design, "observer")
    good = [Measurement(x[1] + 3.0, x[2] + 0.01 * k, x[4] - 20.0) for k in range(4)]
    first = law.step(good[0])
    assert _figures(clean.step(good[0])) == _figures(first)
    with np.errstate(all="ignore"):
        held = law.step(Measurement(x[1], x[2], math.nan))
        assert held.held and _figures(held) == _figures(first)
        held = law.step(good[1], Setpoint(V_ref=math.inf))
    assert held.held and law.held_steps == 2
    for m in good[1:]:
        cmd = law.step(m)
        assert not cmd.held and _figures(cmd) == _figures(clean.step(m))
