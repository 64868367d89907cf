"""Run one offline closed loop and write its run directory (``rig simulate``, ``rig scenario``)."""

from __future__ import annotations

from pathlib import Path

from config.full_config import RigConfig
from config.scenario_catalog import Scenario, controller_config
from scripts.harness import Trajectory, simulate, simulate_continuous
from scripts.plots import plot_response
from scripts.run_directory import new_run_dir, write_config, write_json


def run_offline(
    cfg: RigConfig,
    scenario: Scenario,
    *,
    duration_s: float | None = None,
    continuous: bool = False,
    run_dir: str | Path | None = None,
    runs_root: str | Path | None = None,
    plots: bool = True,
    **options,
) -> tuple[Trajectory, dict, Path]:
    """Simulate ``scenario`` and write config, CSVs, plots and ``summary.json``.

    Returns the trajectory, the summary dict and the run directory.  ``options`` go to
    :func:`scripts.harness.simulate` (``linear``, ``sensor_noise``, ``seed``, ``quantize``).
    """
    if continuous:
        trajectory = simulate_continuous(cfg, scenario, duration_s)
    else:
        trajectory = simulate(cfg, scenario, duration_s, **options)
    directory = new_run_dir(scenario.name, runs_root, run_dir)
    ctrl = controller_config(cfg, scenario)
    write_config(directory, ctrl, {"scenario": scenario.model_dump(mode="json")})
    trajectory.write_csv(directory)
    response = trajectory.summary(cfg)
    mode = ctrl.controller.law.measurement
    expected = scenario.expected_verdict.get(mode)
    summary = {
        "scenario": scenario.name,
        "description": scenario.description,
        "figures": scenario.figures,
        "harness": "in-process continuous controller" if continuous else "in-process lockstep",
        "measurement": mode,
        "sample_time_s": None if continuous else ctrl.controller.law.sample_time_s,
        "duration_s": float(trajectory.t[-1]),
        "options": trajectory.options,
        **response.as_dict(),
        "expected_verdict": expected,
        "matches_expected": None if expected is None else expected == response.verdict,
    }
    write_json(directory / "summary.json", summary)
    if plots:
        title = f"{scenario.name}: {scenario.description}"
        plot_response(directory, trajectory, title)
    return trajectory, summary, directory
