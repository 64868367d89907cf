"""Sampled-data analysis: closed-loop matrix, rho(T), predicted critical T, ``rig predict``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from config import load_config
from flight_computer.analysis import closed_loop_matrix, predict_critical_T, spectral_radius
from flight_computer.discretize import zoh
from flight_computer.factory import build_law
from flight_computer.law import Measurement
from scripts.cli.main import main as rig_main

#: The predicted critical sample times the README once tabled (the docs now compute theirs at
#: build time, docs/hooks.py ``PREDICT_CASES``): ``rig predict --set ...`` overrides and the
#: critical T [s] it printed (None = no crossing up to T_max).
README_TABLE: list[tuple[str, list[str], float | None]] = [
    ("observer, zoh, continuous design", [], 0.0772),
    ("full state", ["controller.law.measurement=full_state", "controller.analysis.T_max=1.0"],
     0.5445),
    ("observer, euler", ["controller.law.observer_discretization=euler"], 0.0193),
    ("observer, tustin", ["controller.law.observer_discretization=tustin"], 0.0990),
    ("observer, zoh, tau 0.01", ["controller.law.computation_delay_s=0.01"], 0.0684),
    ("full state, tau 0.01", ["controller.law.measurement=full_state",
                              "controller.law.computation_delay_s=0.01",
                              "controller.analysis.T_max=1.0"], 0.5688),
    ("observer, euler, tau 0.01", ["controller.law.observer_discretization=euler",
                                   "controller.law.computation_delay_s=0.01"], 0.0197),
    ("observer, tustin, tau 0.01", ["controller.law.observer_discretization=tustin",
                                    "controller.law.computation_delay_s=0.01"], 0.0898),
    ("observer, one whole sample", ["controller.law.delay_one_sample=true"], 0.0487),
    ("observer, discrete redesign", ["controller.design=discrete",
                                     "controller.analysis.T_max=1.0"], None),
    ("observer, discrete redesign, tau 0.01", ["controller.design=discrete",
                                               "controller.law.computation_delay_s=0.01",
                                               "controller.analysis.T_max=1.0"], None),
    ("full state, discrete redesign", ["controller.design=discrete",
                                       "controller.law.measurement=full_state",
                                       "controller.analysis.T_max=1.0"], None),
    ("full state, discrete redesign, tau 0.01", ["controller.design=discrete",
                                                 "controller.law.measurement=full_state",
                                                 "controller.law.computation_delay_s=0.01",
                                                 "controller.analysis.T_max=1.0"], None),
]  # fmt: skip


def _simulate_vs_matrix(overrides: list[str], t: float, steps: int = 12) -> None:
    """Exact linear plant + law.step (command applied tau late) against closed_loop_matrix."""
    cfg = load_config(overrides=overrides)
    law = build_law(cfg, t)
    design = law.design
    tau = law.computation_delay_s
    big = closed_loop_matrix(law)
    rng = np.random.default_rng(2)
    x = rng.normal(size=5) * np.array([2e-3, 0.3, 2e-3, 2e-3, 0.5])
    xi = rng.normal(size=law.linear_model().A.shape[0]) * 1e-5
    law.set_state_vector(xi)
    u_prev = np.zeros(3)
    state = np.concatenate([x, u_prev if tau > 0 else [], xi])
    trim = design.trim_x
    for _ in range(steps):
        m = Measurement(V=trim[1] + x[1], theta=trim[2] + x[2], H=trim[4] + x[4],
                        alpha=trim[0] + x[0], q=trim[3] + x[3])
        cmd = law.step(m)
        u = np.array([cmd.elevator_rad, cmd.flap_rad, cmd.throttle - design.trim_u[2]])
        if tau > 0:
            phi1, g1 = zoh(design.A_plant, design.B_plant, tau)
            x = phi1 @ x + g1 @ u_prev
        phi2, g2 = zoh(design.A_plant, design.B_plant, t - tau)
        x = phi2 @ x + g2 @ u
        u_prev = u
        state = big @ state
        assert np.allclose(state[:5], x, rtol=1e-9, atol=1e-12)
    assert np.allclose(state[-len(xi):], law.state_vector(), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["controller.law.computation_delay_s=0.013"],
        ["controller.law.delay_one_sample=true", "controller.law.observer_discretization=tustin"],
        ["controller.law.measurement=full_state", "controller.law.computation_delay_s=0.02"],
        ["controller.design=discrete", "controller.law.integrator_discretization=trapezoid"],
    ],
)
def test_closed_loop_matrix_matches_simulation(overrides):
    _simulate_vs_matrix(overrides, 0.05)


def test_spectral_radius_brackets_thesis_instability(cfg):
    assert spectral_radius(cfg, 0.04) < 1.0
    assert spectral_radius(cfg, 0.1) > 1.0
    # small T: dominated by the slowest continuous pole, exp(-0.0137 T)
    assert spectral_radius(cfg, 0.002) == pytest.approx(np.exp(-0.01369 * 0.002), abs=1e-6)


def test_critical_t_bisected_to_tolerance(cfg):
    result = predict_critical_T(cfg)
    crit = result["critical_T"]
    assert crit == pytest.approx(0.0772, abs=5e-4)
    tol = cfg.controller.analysis.tolerance_s
    assert spectral_radius(cfg, crit - tol) < 1.0 <= spectral_radius(cfg, crit + tol)
    assert result["crossing"]["angle_rad"] == pytest.approx(1.65, abs=0.02)
    assert len(result["curve"]) == cfg.controller.analysis.points
    assert result["configuration"]["observer_discretization"] == "zoh"


def test_no_crossing_gives_null():
    cfg = load_config(overrides=["controller.law.measurement=full_state"])
    result = predict_critical_T(cfg, T_max=0.3, points=20)
    assert result["critical_T"] is None and result["crossing"] is None
    assert all(rho < 1 for _, rho in result["curve"])


def test_delay_skips_sample_times_not_above_tau():
    cfg = load_config(overrides=["controller.law.computation_delay_s=0.01"])
    result = predict_critical_T(cfg, T_min=0.002, T_max=0.05, points=25)
    assert min(t for t, _ in result["curve"]) > 0.01


@pytest.mark.parametrize("label,overrides,expected", README_TABLE, ids=[r[0] for r in README_TABLE])
def test_readme_table_rows(label, overrides, expected, capsys):
    """Every row: ``rig predict --json --set ...`` runs and prints the tabled T."""
    argv = ["predict", "--json"]
    for item in overrides:
        argv += ["--set", item]
    assert rig_main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"critical_T", "curve", "configuration"}
    if expected is None:
        assert out["critical_T"] is None
    else:
        assert out["critical_T"] == pytest.approx(expected, abs=1e-4)


def test_rig_predict_table(capsys):
    assert rig_main(["predict", "--set", "controller.analysis.points=20"]) == 0
    assert "critical T" in capsys.readouterr().out
