"""``rig envelope``: the operating envelope (section 3.3.5), single-point or gain-scheduled.

Sweeps the configured axes one at a time (or a 2-D ``--grid A,B``), judges each point
(:func:`scripts.envelope.classify`), prints the table (or ``--json``) and writes
``envelope.json`` and ``envelope.png`` into a run directory.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from config.envelope_schema import AxisName
from config.errors import ConfigError
from scripts import envelope as env
from scripts.common import add_config_arguments, load_from_args, print_json
from scripts.records import new_run_dir, write_config, write_json

AXES: tuple[str, ...] = AxisName.__args__  # type: ignore[attr-defined]
COLOURS = {"ok": "tab:green", "sluggish": "tab:olive", "oscillatory": "tab:orange",
           "saturated": "tab:purple", "unstable": "tab:red", "untrimmed": "tab:gray"}  # fmt: skip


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
        "--axes", default=",".join(AXES), help=f"comma-separated subset of {', '.join(AXES)}"
    )
    parser.add_argument("--grid", default=None, metavar="A,B", help="2-D grid of two axes")
    parser.add_argument(
        "--controller",
        choices=("single", "scheduled", "both"),
        default="single",
        help="single-point design, gain-scheduled law, or both (comparison)",
    )
    parser.add_argument("--points", type=int, default=None, help="values per axis (override)")
    parser.add_argument("--duration", type=float, default=None, help="[s] per point (override)")
    parser.add_argument("--workers", type=int, default=None, help="processes (override)")
    parser.add_argument("--run-dir", default=None, help="write here instead of runs/<time>-...")
    parser.set_defaults(func=run)


def _axes(text: str) -> list[str]:
    names = [a.strip() for a in text.split(",") if a.strip()]
    unknown = [a for a in names if a not in AXES]
    if unknown or not names:
        raise ConfigError(f"envelope axes {unknown or text!r} unknown; allowed: {', '.join(AXES)}")
    return names


def run(args: argparse.Namespace) -> int:
    """Sweep, write, print."""
    cfg = load_from_args(args)
    controllers = ["single", "scheduled"] if args.controller == "both" else [args.controller]
    kwargs = {"points": args.points, "duration": args.duration, "workers": args.workers}
    if args.grid:
        axes = _axes(args.grid)
        if len(axes) != 2:
            raise ConfigError(f"--grid needs two axes, got {args.grid!r}")
        results = {c: env.grid(cfg, tuple(axes), c, **kwargs) for c in controllers}
    else:
        axes = _axes(args.axes)
        results = {c: env.sweep(cfg, axes, c, **kwargs) for c in controllers}
    directory = new_run_dir("envelope", explicit=args.run_dir)
    write_config(directory, cfg)
    report = {"criteria": cfg.envelope.criteria.model_dump(),
              "duration_s": args.duration or cfg.envelope.duration_s,
              "grid" if args.grid else "sweep": results, "run_dir": str(directory)}  # fmt: skip
    write_json(directory / "envelope.json", report)
    (_plot_grid if args.grid else _plot_sweep)(directory / "envelope.png", results)
    if args.json:
        print_json(report)
        return 0
    for controller, result in results.items():
        print(f"== {controller} ==")
        print(_grid_table(result) if args.grid else _sweep_table(cfg, result))
    print(f"wrote {directory}", file=sys.stdout)
    return 0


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
