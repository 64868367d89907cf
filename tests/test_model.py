"""The aircraft model, trim, linearization and integrator against the thesis."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from config import load_config
from config.aircraft_schema import FlightCondition
from plant_sim.errors import ModelDomainError, TrimError
from plant_sim.integrator import advance, step
from plant_sim.linearize import analytic_jacobians, design_model, numerical_jacobians
from plant_sim.model import derivatives
from plant_sim.parameters import parameter_vector
from plant_sim.trim import closed_form_trim, numerical_trim, trim
from tests.rig_cli import run_rig

APPENDIX_D_A = np.array([
    [-3.09, -0.18, 0.00, 1.00, 0.00, 0.00, 0.00],
    [0.14, -0.07, -0.32, 0.00, -0.00, 0.00, 0.00],
    [0.00, 0.00, 0.00, 1.00, 0.00, 0.00, 0.00],
    [-0.74, 0.09, 0.00, -1.01, 0.00, 0.00, 0.00],
    [-1.91, 0.00, 1.91, 0.00, 0.00, 0.00, 0.00],
    [0.00, 1.00, 0.00, 0.00, 0.00, 0.00, 0.00],
    [0.00, 0.00, 1.00, 0.00, 0.00, 0.00, 0.00],
])  # fmt: skip
APPENDIX_D_B = np.array([
    [0.00, -0.24, 0.00],
    [0.00, -0.04, -0.16],
    [0.00, 0.00, 0.00],
    [-1.37, -1.48, 0.00],
    [0.00, 0.00, 0.00],
    [0.00, 0.00, 0.00],
    [0.00, 0.00, 0.00],
])  # fmt: skip


def test_rig_linearize_augmented_scaled_matches_appendix_d():
    out = json.loads(run_rig("linearize", "--augmented", "--scaled", "--json").stdout)
    assert out["states"] == ["alpha", "V", "theta", "q", "H", "int_V", "int_theta"]
    assert out["inputs"] == ["elevator", "flap", "throttle"]
    np.testing.assert_allclose(np.array(out["A"]), APPENDIX_D_A, atol=0.01, rtol=0)
    np.testing.assert_allclose(np.array(out["B"]), APPENDIX_D_B, atol=0.01, rtol=0)


def test_rig_trim_gives_errata_item_9():
    out = json.loads(run_rig("trim", "--json").stdout)
    assert out["controls"]["flap"] == pytest.approx(0.482, abs=1e-3)
    assert out["controls"]["throttle"] == pytest.approx(0.275, abs=1e-3)
    assert out["controls"]["elevator"] == pytest.approx(2.23, abs=0.01)
    assert out["state"] == pytest.approx(
        {"alpha": 0.0, "V": 190.66, "theta": 0.0, "q": 0.0, "H": 2000.0}
    )
    assert out["residual"] < 1e-10


def test_closed_form_and_numerical_trim_agree(cfg):
    closed = closed_form_trim(cfg.aircraft, cfg.flight_condition)
    numeric = numerical_trim(cfg.aircraft, cfg.flight_condition)
    np.testing.assert_allclose(closed.u, numeric.u, rtol=1e-9)
    assert closed.residual < 1e-10 and numeric.residual < 1e-10


def test_equilibrium_shift_of_figure_5_5(cfg):
    point = trim(cfg.aircraft, FlightCondition(V=170.0, H=2000.0, theta=0.06))
    assert point.x[0] == pytest.approx(0.06)  # level flight: alpha = theta
    assert point.residual < 1e-10
    assert np.linalg.norm(derivatives(point.x, point.u, parameter_vector(cfg.aircraft))) < 1e-10


def test_trim_outside_limits_names_the_control_and_where_it_would_go(cfg):
    with pytest.raises(TrimError) as err:
        trim(cfg.aircraft, FlightCondition(V=400.0, H=2000.0, theta=0.0))
    assert "throttle would have to be -1.5" in str(err.value)
    assert "allowed 0.0 .. 1.0" in str(err.value)


def test_rig_trim_reports_impossible_condition_clearly():
    result = run_rig("trim", "--set", "flight_condition.V=400", check=False)
    assert result.returncode == 2
    assert "throttle would have to be" in result.stderr


CONDITIONS = [
    ([], [0.0, 0.0, 0.0, 0.0, 0.0]),
    (["aircraft.Xcg=0.15"], [0.0, 0.0, 0.0, 0.0, 0.0]),
    (["aircraft.rho=0.0036315"], [0.0, 0.0, 0.0, 0.0, 0.0]),
    (["flight_condition.V=170", "flight_condition.theta=0.06"], [0.0, 0.0, 0.0, 0.0, 0.0]),
    ([], [0.04, 12.0, -0.05, 0.2, 150.0]),  # off-equilibrium point
]


@pytest.mark.parametrize(("overrides", "offset"), CONDITIONS)
@pytest.mark.parametrize("method", ["complex_step", "central"])
def test_analytic_jacobians_match_numerical(overrides, offset, method):
    cfg = load_config(overrides=overrides)
    point = trim(cfg.aircraft, cfg.flight_condition)
    params = parameter_vector(cfg.aircraft)
    x = point.x + np.array(offset)
    a, b = analytic_jacobians(x, point.u, params)
    a_num, b_num = numerical_jacobians(x, point.u, params, method=method)
    tolerance = 1e-6 if method == "complex_step" else 1e-5
    for analytic, numeric in ((a, a_num), (b, b_num)):
        scale = np.maximum(np.abs(analytic), 1e-3 * np.abs(analytic).max())
        assert np.max(np.abs(analytic - numeric) / scale) < tolerance


def test_augmented_system_tracks_v_and_theta(cfg, params, nominal_trim):
    a, b = design_model(nominal_trim.x, nominal_trim.u, params, augmented=True, scaled=False)
    assert a.shape == (7, 7) and b.shape == (7, 3)
    assert a[5, 1] == 1.0 and a[6, 2] == 1.0
    assert not b[5:].any()


def test_rk4_matches_solve_ivp_over_10_s(params, nominal_trim):
    x0 = nominal_trim.x + np.array([0.0, 15.0, -0.05, 0.0, 0.0])
    u = nominal_trim.u
    reference = solve_ivp(
        lambda _t, x: derivatives(x, u, params),
        (0.0, 10.0),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    ).y[:, -1]
    end = advance(x0, u, params, None, 1e-3, 10_000)
    np.testing.assert_allclose(end, reference, rtol=1e-9, atol=1e-9)


def test_disturbance_is_added_to_xdot(params, nominal_trim):
    d = np.array([0.0, 10.0, 0.08, 0.0, 0.0])
    plain = derivatives(nominal_trim.x, nominal_trim.u, params)
    np.testing.assert_allclose(derivatives(nominal_trim.x, nominal_trim.u, params, d), plain + d)


@pytest.mark.parametrize(
    "state",
    [[0.0, -5.0, 0.0, 0.0, 2000.0], [0.0, np.nan, 0.0, 0.0, 2000.0], [2.0, 190.0, 0.0, 0.0, 0.0]],
)
def test_out_of_domain_state_raises_instead_of_nan(params, nominal_trim, state):
    with pytest.raises(ModelDomainError, match="out of the model's domain"):
        derivatives(state, nominal_trim.u, params)


def test_divergent_integration_raises_naming_the_step(params, nominal_trim):
    full_nose_up = np.array([nominal_trim.u[0] - 3.0, nominal_trim.u[1], 1.0])
    with pytest.raises(ModelDomainError, match=r"state after RK4 step \d+ of 100000"):
        advance(nominal_trim.x, full_nose_up, params, None, 1e-3, 100_000)


def test_single_step_equals_advance_by_one(params, nominal_trim):
    x0 = nominal_trim.x + np.array([0.01, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(
        step(x0, nominal_trim.u, params, h=1e-3), advance(x0, nominal_trim.u, params, None, 1e-3, 1)
    )


def test_trim_without_throttle_authority_is_a_clear_error():
    result = run_rig("trim", "--set", "aircraft.Cpnt=0", check=False)
    assert result.returncode == 2
    assert "the throttle has no effect on thrust" in result.stderr
    assert "Traceback" not in result.stderr


def test_the_complex_step_path_runs_with_numba_disabled():
    """``NUMBA_DISABLE_JIT=1`` (the vcan guest's setting): a complex state still reaches the
    kernel's Python original (``py_func``), as the sensitivity equations need."""
    import os
    import subprocess
    import sys

    probe = ("import numpy as np; from plant_sim.model import derivatives; "
             "from plant_sim.parameters import parameter_vector; from config import load_config; "
             "x = np.array([0.05, 190.0, 0.05, 0.0, 2000.0]) + 1e-20j; "
             "p = parameter_vector(load_config().aircraft); "
             "print(derivatives(x, np.array([0.0, 0.0, 0.5]), p).dtype)")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, timeout=120)
    assert result.returncode == 0 and result.stdout.strip() == "complex128", result.stderr
