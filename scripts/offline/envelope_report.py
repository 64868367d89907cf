"""An envelope run: the sweeps or the grid of each controller, and its files.

:func:`run_envelope` sweeps the configured axes one at a time (or a 2-D grid), judging each
point (:func:`scripts.offline.envelope.classify`), and writes ``envelope.json``,
``envelope.csv`` (one row per point) and ``envelope.png`` into a run directory.  A Ctrl-C
keeps the points that finished (the others ``not_run``) and marks the report
``"interrupted": true``; a signal that comes once the points are done waits until the files
are written.
"""

from __future__ import annotations

from pathlib import Path

from bus.runtime.records import CsvLog
from bus.runtime.signals import StopSignals
from config.envelope_schema import AxisName
from scripts.offline import envelope as env
from scripts.run_directory import new_run_dir, write_config, write_json

AXES: tuple[str, ...] = AxisName.__args__  # type: ignore[attr-defined]
COLOURS = {"ok": "tab:green", "sluggish": "tab:olive", "oscillatory": "tab:orange",
           "saturated": "tab:purple", "unstable": "tab:red", "untrimmed": "tab:gray",
           env.NOT_RUN: "lightgray"}  # fmt: skip
CSV_COLUMNS = ("controller", "axis", *AXES, "class", "flags", "settling_time_s",
               "saturation_time_s", "spectral_radius", "min_damping", "peak_elevator",
               "peak_flap", "peak_throttle", "reason")  # fmt: skip


def run_envelope(cfg, controllers: list[str], axes: list[str], grid: list[str] | None, *,
                 points: int | None, duration: float | None, workers: int | None,
                 run_dir: str | None) -> tuple[dict, Path]:
    """Sweep (or grid) every controller, write the run directory; ``(report, directory)``.

    Stops at the first controller a Ctrl-C (or an unfinished point) interrupted; the report's
    ``interrupted`` says so and ``controllers_not_run`` names the rest."""
    kwargs = {"points": points, "duration": duration, "workers": workers}
    results: dict = {}
    interrupted = False
    with StopSignals():  # a signal ends the points only (run_points); else it waits
        for controller in controllers:
            if grid:
                results[controller] = env.grid(cfg, tuple(grid), controller, **kwargs)
            else:
                results[controller] = env.sweep(cfg, axes, controller, **kwargs)
            if env.unfinished(results[controller]):
                interrupted = True
                break
        directory = new_run_dir("envelope", explicit=run_dir)
        write_config(directory, cfg)
        report = {"criteria": cfg.envelope.criteria.model_dump(),
                  "duration_s": duration or cfg.envelope.duration_s,
                  "grid" if grid else "sweep": results, "run_dir": str(directory),
                  "interrupted": interrupted,
                  "controllers_not_run": [c for c in controllers if c not in results]}  # fmt: skip
        write_json(directory / "envelope.json", report)
        write_csv(directory / "envelope.csv", cfg, results, bool(grid))
        if results:
            (plot_grid if grid else plot_sweep)(directory / "envelope.png", results)
    return report, directory


def finished_points(results: dict, grid: bool) -> int:
    """Points of ``results`` that ran (not ``not_run``)."""
    return sum(r["class"] != env.NOT_RUN for _, r in rows(results, grid))


def rows(results: dict, grid: bool):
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
        for axis, row in rows(results, grid):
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


def plot_sweep(path, results: dict) -> None:
    from scripts.offline.plots import plt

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


def plot_grid(path, results: dict) -> None:
    from scripts.offline.plots import plt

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
