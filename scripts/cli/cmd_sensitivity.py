"""``rig sensitivity``: trajectory sensitivity p dx/dp (thesis chapter 4, figures 8.x).

Integrates eqs. 4.1 / 4.2 beside the linearized closed loop
(:func:`flight_computer.sensitivity.trajectory_sensitivity`), writes ``sensitivity.csv``,
``states.png`` and ``sensitivity.png`` into a run directory, and optionally checks the curves
against central finite differences of the nonlinear simulation (``--check FRACTION``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from bus.runtime.arguments import add_config_arguments, load_from_args, number, seconds
from bus.runtime.records import CsvLog
from config.scenario_catalog import FULL_STATE_SUFFIX, Scenario, load_scenario
from flight_computer.sensitivity import SensitivityResult, trajectory_sensitivity
from plant_sim.model import STATE_NAMES
from plant_sim.parameters import parameter_index, parameter_vector
from scripts.cli.output import print_json
from scripts.plots import STATE_LABELS, plot_series
from scripts.run_directory import new_run_dir, write_config, write_json

#: The thesis's check (section 4.2): pitch angle near 1.2 s under a -25 % Xcg shift.
THESIS_CHECK_TIME_S = 1.2
THESIS_CHECK_FRACTION = -0.25


def shifted(scenario: Scenario, parameter: str, value: float) -> Scenario:
    """``scenario`` with the plant-only override ``aircraft.<parameter>=value`` appended."""
    override = f"aircraft.{parameter}={float(value)!r}"
    return scenario.model_copy(update={"plant_overrides": [*scenario.plant_overrides, override]})


def finite_difference(
    cfg,
    scenario: Scenario,
    parameter: str,
    fraction: float = 0.05,
    duration_s: float | None = None,
    continuous: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Central difference p dx/dp of the *nonlinear* closed loop, ``(t, (N, 5))``.

    Runs ``scenario`` with the plant's ``parameter`` at p (1 + fraction) and p (1 - fraction)
    (plant-only: the controller keeps its nominal design) and returns
    ``(x_plus - x_minus) / (2 fraction)``.  ``continuous`` uses the continuous controller
    (:func:`scripts.harness.simulate_continuous`, what eqs. 4.1/4.2 model); otherwise the
    sampled law with ideal converters.
    """
    from scripts.harness import simulate, simulate_continuous

    p = float(parameter_vector(cfg.aircraft)[parameter_index(parameter)])
    runs = []
    for sign in (1.0, -1.0):
        case = shifted(scenario, parameter, p * (1.0 + sign * fraction))
        if continuous:
            runs.append(simulate_continuous(cfg, case, duration_s=duration_s))
        else:
            runs.append(simulate(cfg, case, duration_s=duration_s, quantize=False))
    n = min(len(runs[0].t), len(runs[1].t))
    return runs[0].t[:n], (runs[0].truth[:n] - runs[1].truth[:n]) / (2.0 * fraction)


def agreement(result: SensitivityResult, t: np.ndarray, fd: np.ndarray) -> list[float]:
    """Per state, max |finite difference - sensitivity| over the run / max |sensitivity|."""
    model = np.column_stack([np.interp(t, result.t, col) for col in result.sensitivity.T])
    peak = np.max(np.abs(model), axis=0) + 1e-300
    return (np.max(np.abs(fd - model), axis=0) / peak).tolist()


def register(subparsers) -> None:
    """Add the ``sensitivity`` subcommand."""
    parser = subparsers.add_parser(
        "sensitivity",
        help="trajectory sensitivity p dx/dp (eqs. 4.1/4.2, figures 8.x)",
        description="Integrate the sensitivity equations beside the linearized closed loop of a "
        "scenario for one model parameter; write CSV and PNG into a run directory.",
    )
    add_config_arguments(parser)
    parser.add_argument("--param", default="Xcg", help="model parameter name (default Xcg)")
    parser.add_argument("--scenario", default="perturbation", help="catalog scenario")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--observer",
        dest="mode",
        action="store_const",
        const="observer",
        help="with the reduced-order observer (eq. 4.2)",
    )
    mode.add_argument(
        "--full-state",
        dest="mode",
        action="store_const",
        const="full_state",
        help="all states fed back (eq. 4.1)",
    )
    parser.add_argument("--duration", type=seconds, default=None, help="[s] (default: scenario's)")
    parser.add_argument("--dt", type=seconds, default=0.01, help="output interval [s]")
    parser.add_argument(
        "--observer-start",
        choices=("truth", "trim"),
        default="truth",
        help="observer estimate at t=0: the true alpha, q (continuous "
        "reference) or their trim values (the sampled law's start)",
    )
    parser.add_argument(
        "--thesis-form",
        action="store_true",
        help="leave out df/dp at trim (eq. 4.1 on a linear model whose matrices "
        "alone change, as the thesis computed it)",
    )
    parser.add_argument(
        "--check",
        type=number(float, gt=0, lt=1),
        default=None,
        metavar="FRACTION",
        help="also run nonlinear central finite differences at +-FRACTION p",
    )
    parser.add_argument("--run-dir", default=None, help="write here instead of runs/<time>-...")
    parser.set_defaults(func=run, mode=None)


def run(args: argparse.Namespace) -> int:
    """Compute, write the run directory, print where (and the summary)."""
    cfg = load_from_args(args)
    scenario = load_scenario(args.scenario.removesuffix(FULL_STATE_SUFFIX), args.config)
    if args.mode == "full_state" or (
        args.mode is None and args.scenario.endswith(FULL_STATE_SUFFIX)
    ):
        scenario = load_scenario(scenario.name + FULL_STATE_SUFFIX, args.config)
    observer = None if args.mode is None else args.mode == "observer"
    result = trajectory_sensitivity(
        cfg, scenario, args.param, duration_s=args.duration, dt_s=args.dt, observer=observer,
        observer_start=args.observer_start, trim_forcing=not args.thesis_form,
    )  # fmt: skip
    mode = "observer" if result.observer else "full_state"
    directory = new_run_dir(f"sensitivity-{args.param}-{scenario.name}", explicit=args.run_dir)
    write_config(directory, cfg, {"scenario": scenario.model_dump()})
    check = None
    overlays = None
    if args.check:
        t, fd = finite_difference(cfg, scenario, args.param, args.check, result.t[-1])
        check = {"fraction": args.check, "max_relative_error": dict(zip(STATE_NAMES,
                 agreement(result, t, fd), strict=True))}  # fmt: skip
        overlays = {f"nonlinear FD ±{args.check:g}": (t, fd)}
    summary = _summary(result, scenario, mode, args, check)
    _write(directory, result, overlays, f"{scenario.name}, p = {args.param} ({mode})")
    write_json(directory / "summary.json", summary)
    summary["run_dir"] = str(directory)
    if args.json:
        print_json(summary)
        return 0
    at = summary["sensitivity_at_1_2_s"]
    print(f"sensitivity to {args.param} = {result.value:g} ({mode}), scenario {scenario.name}")
    print("p dx/dp at t = 1.2 s: " + ", ".join(f"{k} {v:+.4g}" for k, v in at.items()))
    print(
        f"thesis check: -25 % {args.param} moves theta(1.2 s) by about "
        f"{summary['thesis_check']['predicted_theta_change_rad']:+.4f} rad"
    )
    if check:
        print(
            "nonlinear FD agreement (max error / peak): "
            + ", ".join(f"{k} {v:.1%}" for k, v in check["max_relative_error"].items())
        )
    print(f"wrote {directory}", file=sys.stdout)
    return 0


def _summary(result, scenario, mode, args, check) -> dict:
    at = result.at(THESIS_CHECK_TIME_S)
    peak = np.argmax(np.abs(result.sensitivity), axis=0)
    return {
        "parameter": result.parameter, "value": result.value, "scenario": scenario.name,
        "mode": mode, "observer_start": args.observer_start, "trim_forcing": not args.thesis_form,
        "sensitivity_at_1_2_s": dict(zip(STATE_NAMES, map(float, at), strict=True)),
        "peak_sensitivity": {
            n: {"t_s": float(result.t[i]), "value": float(result.sensitivity[i, j])}
            for j, (n, i) in enumerate(zip(STATE_NAMES, peak, strict=True))},
        "thesis_check": {"time_s": THESIS_CHECK_TIME_S, "fraction": THESIS_CHECK_FRACTION,
                         "predicted_theta_change_rad": float(THESIS_CHECK_FRACTION * at[2]),
                         "thesis_sensitivity": 0.016, "thesis_theta_change_rad": -0.004},
        "finite_difference_check": check,
        "files": ["sensitivity.csv", "states.png", "sensitivity.png", "summary.json"],
    }  # fmt: skip


def _write(directory, result: SensitivityResult, overlays, title: str) -> None:
    columns = (
        "t",
        *STATE_NAMES,
        *(f"S_{n}" for n in STATE_NAMES),
        "elevator_dev",
        "flap_dev",
        "throttle_dev",
        "S_elevator",
        "S_flap",
        "S_throttle",
    )
    with CsvLog(directory / "sensitivity.csv", columns) as log:
        for k, t in enumerate(result.t):
            log.write(
                [
                    t,
                    *result.states[k],
                    *result.sensitivity[k],
                    *result.controls[k],
                    *result.control_sensitivity[k],
                ]
            )
    plot_series(
        directory / "states.png",
        result.t,
        result.states,
        STATE_LABELS,
        f"State response of linearized system — {title}",
    )
    labels = [f"p ∂{n}/∂p" for n in ("α", "V", "θ", "q", "H")]
    plot_series(
        directory / "sensitivity.png",
        result.t,
        result.sensitivity,
        labels,
        f"System sensitivity with respect to {result.parameter} — {title}",
        overlays=overlays,
    )
