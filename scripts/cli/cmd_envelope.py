"""``rig envelope``: the operating envelope (section 3.3.5), single-point or gain-scheduled.

Sweeps the configured axes one at a time (or a 2-D ``--grid A,B``), judges each point
(:func:`scripts.envelope.classify`), prints the table (or ``--json``) and writes
``envelope.json``, ``envelope.csv`` (one row per point) and ``envelope.png`` into a run
directory.  A Ctrl-C writes the points that finished (the others ``not_run``), marks the
report ``"interrupted": true`` and exits with 3 (``rig up``'s code for ``interrupted``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from bus.runtime.arguments import add_config_arguments, load_from_args, number, seconds
from bus.runtime.records import CsvLog
from config.envelope_schema import AxisName
from config.verdicts import Verdict
from scripts import envelope as env
from scripts.cli.output import print_json
from scripts.run_directory import new_run_dir, write_config, write_json

AXES: tuple[str, ...] = AxisName.__args__  # type: ignore[attr-defined]
COLOURS = {"ok": "tab:green", "sluggish": "tab:olive", "oscillatory": "tab:orange",
           "saturated": "tab:purple", "unstable": "tab:red", "untrimmed": "tab:gray",
           env.NOT_RUN: "lightgray"}  # fmt: skip
CSV_COLUMNS = ("controller", "axis", *AXES, "class", "flags", "settling_time_s",
               "saturation_time_s", "spectral_radius", "min_damping", "peak_elevator",
               "peak_flap", "peak_throttle", "reason")  # fmt: skip


def register(subparsers) -> None:
    """Add the ``envelope`` subcommand."""
    parser = subparsers.add_parser(
        "envelope",
        help="operating envelope: sweep V, theta set point, disturbance, Xcg, rho",
        description="Sweep each envelope axis (config envelope.axes) one at a time, or two on a "
        "grid, run the nonlinear closed loop at every point in parallel and judge it "
        "(envelope.criteria).",
    )
    add_config_arguments(parser)
    parser.add_argument(
        "--axes", type=axes_type(), default=list(AXES),
        help=f"comma-separated subset of {', '.join(AXES)}",
    )
    parser.add_argument("--grid", type=axes_type(2), default=None, metavar="A,B",
                        help="2-D grid of two axes")
    parser.add_argument(
        "--controller",
        choices=("single", "scheduled", "both"),
        default="single",
        help="single-point design, gain-scheduled law, or both (comparison)",
    )
    parser.add_argument("--points", type=number(int, ge=2, le=200), default=None,
                        help="values per axis (override)")
    parser.add_argument("--duration", type=seconds, default=None,
                        help="[s] per point (override)")
    parser.add_argument("--workers", type=number(int, ge=1, le=64), default=None,
                        help="processes (override)")
    parser.add_argument("--run-dir", default=None, help="write here instead of runs/<time>-...")
    parser.set_defaults(func=run)


def axes_type(exactly: int | None = None):
    """An ``argparse`` type: comma-separated distinct envelope axes (``exactly`` of them)."""

    def parse(text: str) -> list[str]:
        names = [a.strip() for a in text.split(",") if a.strip()]
        unknown = [a for a in names if a not in AXES]
        if unknown or not names:
            raise argparse.ArgumentTypeError(
                f"unknown axes {unknown} in {text!r}; allowed: {', '.join(AXES)}")
        if len(set(names)) != len(names) or (exactly and len(names) != exactly):
            need = f"{exactly} distinct axes" if exactly else "distinct axes"
            raise argparse.ArgumentTypeError(f"needs {need}, got {text!r}")
        return names

    parse.__name__ = "axes"
    return parse


def run(args: argparse.Namespace) -> int:
    """Sweep, write, print (exit 3 after a Ctrl-C, with what finished written)."""
    cfg = load_from_args(args)
    controllers = ["single", "scheduled"] if args.controller == "both" else [args.controller]
    kwargs = {"points": args.points, "duration": args.duration, "workers": args.workers}
    results: dict = {}
    interrupted = False
    for controller in controllers:
        try:
            if args.grid:
                results[controller] = env.grid(cfg, tuple(args.grid), controller, **kwargs)
            else:
                results[controller] = env.sweep(cfg, args.axes, controller, **kwargs)
        except KeyboardInterrupt:
            interrupted = True
        if interrupted or env.unfinished(results[controller]):
            interrupted = True
            break
    directory = new_run_dir("envelope", explicit=args.run_dir)
    write_config(directory, cfg)
    report = {"criteria": cfg.envelope.criteria.model_dump(),
              "duration_s": args.duration or cfg.envelope.duration_s,
              "grid" if args.grid else "sweep": results, "run_dir": str(directory),
              "interrupted": interrupted,
              "controllers_not_run": [c for c in controllers if c not in results]}  # fmt: skip
    write_json(directory / "envelope.json", report)
    write_csv(directory / "envelope.csv", cfg, results, bool(args.grid))
    if results:
        (_plot_grid if args.grid else _plot_sweep)(directory / "envelope.png", results)
    if interrupted:
        done = sum(r["class"] != env.NOT_RUN for _, r in _rows(results, bool(args.grid)))
        print(f"rig envelope: interrupted; {done} points finished, written to {directory}",
              file=sys.stderr)
    if args.json:
        print_json(report)
    else:
        for controller, result in results.items():
            print(f"== {controller} ==")
            print(_grid_table(result) if args.grid else _sweep_table(cfg, result))
        print(f"wrote {directory}", file=sys.stdout)
    return Verdict.INTERRUPTED.exit_code if interrupted else 0


def _rows(results: dict, grid: bool):
    """``(axis label, row)`` of every point of every controller, in sweep order."""
    for result in results.values():
        if grid:
            yield from ((",".join(result["axes"]), row) for row in result["rows"])
        else:
            for axis, data in result.items():
                yield from ((axis, row) for row in data["rows"])


def write_csv(path, cfg, results: dict, grid: bool) -> None:
    """``envelope.csv``: one row per point; axes not swept at a point hold their nominal value."""
    nominal = {axis: env.nominal_value(cfg, axis) for axis in AXES}
    with CsvLog(path, CSV_COLUMNS, text=("controller", "axis", "class", "flags", "reason")) as log:
        for axis, row in _rows(results, grid):
            peaks = row.get("peak_control_deviation") or {}
            log.write({
                **nominal, **row["point"], "controller": row["controller"], "axis": axis,
                "class": row["class"], "flags": "+".join(row["flags"]),
                "settling_time_s": row.get("settling_time_s"),
                "saturation_time_s": row.get("saturation_time_s"),
                "spectral_radius": row.get("spectral_radius"),
                "min_damping": row.get("min_damping"), "peak_elevator": peaks.get("elevator"),
                "peak_flap": peaks.get("flap"), "peak_throttle": peaks.get("throttle"),
                "reason": row.get("reason", ""),
            })  # fmt: skip


def _sweep_table(cfg, result: dict) -> str:
    lines = [f"{'axis':<11}{'nominal':>9}  {'low':>9} {'high':>9}   below / above the range"]
    for axis, data in result.items():
        b = data["boundary"]
        fmt = lambda v: "-" if v is None else f"{v:g}"  # noqa: E731
        lines.append(f"{axis:<11}{env.nominal_value(cfg, axis):>9g}  {fmt(b['low']):>9} "
                     f"{fmt(b['high']):>9}   {b['low_limit'] or '(sweep end)'} / "
                     f"{b['high_limit'] or '(sweep end)'}  [{env.UNITS[axis]}]"
                     + (f"  {b['note']}" if b.get("note") else ""))  # fmt: skip
    lines.append("")
    for axis, data in result.items():
        cells = " ".join(f"{r['point'][axis]:g}:{r['class'][:4]}" for r in data["rows"])
        lines.append(f"  {axis}: {cells}")
    return "\n".join(lines)


def _grid_table(result: dict) -> str:
    (a, b), (first, second) = result["axes"], result["values"]
    classes = np.array([r["class"][:4] for r in result["rows"]]).reshape(len(first), len(second))
    corner = f"{a} / {b}"
    lines = [f"{corner:>12} " + " ".join(f"{v:>7g}" for v in second)]
    lines += [
        f"{v:>12g} " + " ".join(f"{c:>7}" for c in row)
        for v, row in zip(first, classes, strict=True)
    ]
    return "\n".join(lines)


def _plot_sweep(path, results: dict) -> None:
    from scripts.plots import plt

    controllers = list(results)
    axes_names = list(next(iter(results.values())))
    fig, axes = plt.subplots(len(axes_names), 1, figsize=(8, 1.2 * len(axes_names) + 1.2),
                             squeeze=False)  # fmt: skip
    for i, axis in enumerate(axes_names):
        ax = axes[i, 0]
        for j, controller in enumerate(controllers):
            rows = results[controller][axis]["rows"]
            xs = [r["point"][axis] for r in rows]
            ax.scatter(xs, [j] * len(xs), c=[COLOURS[r["class"]] for r in rows], s=60, marker="s")
        ax.set_yticks(range(len(controllers)), controllers, fontsize=8)
        ax.set_ylim(-0.7, len(controllers) - 0.3)
        ax.set_xlabel(f"{axis} [{env.UNITS[axis]}]", fontsize=8)
    handles = [plt.Line2D([], [], marker="s", ls="", color=c, label=k) for k, c in COLOURS.items()]
    fig.legend(handles=handles, loc="upper center", ncol=len(COLOURS), fontsize=7)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_grid(path, results: dict) -> None:
    from scripts.plots import plt

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 4.2), squeeze=False)
    for ax, (controller, result) in zip(axes[0], results.items(), strict=True):
        a, b = result["axes"]
        for r in result["rows"]:
            ax.scatter(r["point"][b], r["point"][a], c=COLOURS[r["class"]], s=120, marker="s")
        ax.set_xlabel(f"{b} [{env.UNITS[b]}]")
        ax.set_ylabel(f"{a} [{env.UNITS[a]}]")
        ax.set_title(controller)
    handles = [plt.Line2D([], [], marker="s", ls="", color=c, label=k) for k, c in COLOURS.items()]
    fig.legend(handles=handles, loc="upper center", ncol=len(COLOURS), fontsize=7)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    fig.savefig(path, dpi=110)
    plt.close(fig)
