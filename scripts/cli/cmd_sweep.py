"""``rig sweep``: sweep the sample time, measure the instability, compare with ``rig predict``."""

from __future__ import annotations

import sys

from bus.runtime.arguments import add_config_arguments, load_from_args, number, seconds
from bus.runtime.records import CsvLog
from bus.runtime.signals import StopSignals
from config.scenario_catalog import load_scenario
from config.verdicts import Verdict
from scripts.cli.output import print_json
from scripts.offline.plots import plot_sweep
from scripts.offline.sweep import grid, in_process_run, sweep, usable_periods
from scripts.run_directory import new_run_dir, write_config, write_json


def register(subparsers) -> None:
    """Add the ``sweep`` subcommand."""
    parser = subparsers.add_parser(
        "sweep",
        help="sample-time sweep: measured vs predicted critical T (thesis: 0.08 s)",
        description="Run the probe scenario over a range of sample times, estimate the growth "
        "rate of each response, and bisect the stable/unstable boundary.",
    )
    add_config_arguments(parser)
    sample_time = number(float, gt=0, le=1.0)
    parser.add_argument("--from", dest="t_from", type=sample_time, default=0.01,
                        help="first T [s]")
    parser.add_argument("--to", dest="t_to", type=sample_time, default=0.14, help="last T [s]")
    parser.add_argument("--step", type=sample_time, default=0.01, help="grid step [s]")
    parser.add_argument(
        "--tolerance",
        type=seconds,
        default=0.002,
        help="half-width of the final bracket [s] (default 0.002)",
    )
    parser.add_argument("--duration", type=seconds, default=30.0, help="simulated s per point")
    parser.add_argument("--scenario", default="probe", help="scenario to run at each T")
    parser.add_argument(
        "--workers",
        type=number(int, ge=1, le=64),
        default=2,
        help="parallel processes (in-process lockstep only; bus runs go one by one)",
    )
    parser.add_argument(
        "--transport",
        choices=("zenoh", "can"),
        default=None,
        help="run every point as two processes over this bus (default: in process)",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="run every point in real time over the bus (default transport zenoh)",
    )
    parser.add_argument("--run-dir", default=None, help="write here (default runs/<time>-sweep)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    """Sweep, write CSV/PNG/JSON into the run directory, print the result.

    Exit code 1 when a point failed (the others are still judged and written), 3 when a
    signal ended the sweep early (the points that finished are written).
    """
    cfg = load_from_args(args)
    scenario = load_scenario(args.scenario, args.config)
    periods = grid(args.t_from, args.t_to, args.step)
    usable_periods(cfg, periods)  # refused before a run directory exists
    directory = new_run_dir("sweep", None, args.run_dir)
    runner, workers, mode = in_process_run, args.workers, "lockstep-in-process"
    if args.transport or args.realtime:
        from scripts.rig.sweep_bus import BusRunner

        runner = BusRunner(
            args.config,
            tuple(args.overrides),
            args.transport or "zenoh",
            args.realtime,
            str(directory / "points"),
        )
        workers, mode = 1, runner.mode
    with StopSignals() as held:  # a signal after the points waits: the sweep is written whole
        result = sweep(
            cfg,
            scenario,
            periods,
            args.duration,
            tolerance_s=args.tolerance,
            workers=workers,
            runner=runner,
            progress=not args.no_progress and not args.json,
        )
        result["configuration"]["harness"] = mode
        write_config(directory, cfg)
        write_json(directory / "sweep.json", result)
        if result["rows"]:
            write_rows(directory / "sweep.csv", result["rows"])
            plot_sweep(directory / "sweep.png", result)
    result["run_dir"] = str(directory)
    if held.first and not result["interrupted"]:
        print(f"rig sweep: {held.first} came after the last point; the sweep is complete, "
              f"written to {directory}", file=sys.stderr)
    failed = [row for row in result["rows"] if row["verdict"] == Verdict.FAILED]
    for row in failed:
        print(f"rig sweep: point T = {row['T']} s failed: {row['note']}", file=sys.stderr)
    code = 1 if failed else 0
    if result["interrupted"]:
        code = Verdict.INTERRUPTED.exit_code
        print(f"rig sweep: interrupted by {result['interrupted']}; {len(result['rows'])} "
              f"points finished, written to {directory}", file=sys.stderr)
    if args.json:
        print_json(result)
        return code
    print(f"{'T [s]':>8} {'growth [1/s]':>13} {'predicted':>10} {'f_pred [Hz]':>11}  verdict")
    for row in result["rows"]:
        growth = "—" if row["growth_rate"] is None else f"{row['growth_rate']:.4f}"
        print(
            f"{row['T']:8.4f} {growth:>13} {row['predicted_growth_rate']:10.4f} "
            f"{row['predicted_frequency_hz']:11.2f}  {row['verdict']} {row['note']}"
        )
    measured, predicted = result["critical_T_measured"], result["critical_T_predicted"]
    print(
        f"critical T measured:  {measured if measured is None else round(measured, 4)} s "
        f"(bracket {result['bracket']})"
    )
    print(f"critical T predicted: {predicted if predicted is None else round(predicted, 4)} s")
    print(f"run directory: {directory}", file=sys.stdout)
    return code


def write_rows(path, rows: list[dict]) -> None:
    """Every sweep point as CSV (a value that does not exist, a failed point's growth, is nan)."""
    with CsvLog(path, list(rows[0]), text=("verdict", "note")) as log:
        for row in rows:
            log.write(row)
