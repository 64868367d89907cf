"""README command one's real-time figures: default ``rig up`` runs in a row, each against
the floor its own nodes measured.

Each run is a default ``rig up`` (Zenoh on free ports, its 30 s scenario).  Per run it prints
the timing verdict and cause, the plant's overrun fraction, lateness p99 and max, the floor's
figures, whether the run held the floor's margin
(:func:`bus.runtime.host_floor.against_floor`), the plant's stalls by cause and whether the
nodes held the CPU latency request.  ``--summaries DIR ...`` reads runs already made instead
(their ``summary.json``).  One JSON line; ``--output FILE`` also writes it.

Run: ``python -m bench.bench_rig_up [--runs 3]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.results_file import add_output_option, host, publish
from bus.runtime.host_floor import against_floor

ROOT = Path(__file__).resolve().parents[1]


def figures(run_dir: Path) -> dict:
    """The timing figures of one run directory (see the module)."""
    summary = json.loads((run_dir / "summary.json").read_text())
    timing = summary["timing"]
    step, floor = timing["plant_step"], (timing.get("host_floor") or {}).get("plant") or {}
    sched = (summary.get("scheduling") or {}).get("plant") or {}
    return {"run": run_dir.name, "duration_s": summary.get("duration_s"),
            "verdict": summary.get("verdict"), "timing_verdict": summary.get("timing_verdict"),
            "timing_cause": summary.get("timing_cause"),
            "overrun_fraction": step.get("overrun_fraction"), "p99_s": step.get("p99_s"),
            "max_s": step.get("max_s"),
            "floor_overrun_fraction": floor.get("overrun_fraction"),
            "floor_p99_s": floor.get("p99_s"),
            "held_floor": against_floor(floor, step)["met"] if floor else None,
            "stalls": ((timing.get("stalls") or {}).get("plant") or {}).get("by_cause"),
            "cpu_latency_held": sched.get("cpu_latency_held")}


def run_rigs(count: int, runs_dir: Path) -> list[Path]:
    """``count`` default ``rig up`` runs in a row under ``runs_dir``; their directories."""
    dirs = []
    for index in range(count):
        run_dir = runs_dir / f"run{index}"
        done = subprocess.run([sys.executable, "-m", "scripts.cli.main", "up", "--free-ports",
                               "--run-dir", str(run_dir)], cwd=ROOT, capture_output=True,
                              text=True, timeout=600)
        if not (run_dir / "summary.json").exists():
            raise SystemExit(f"rig up run {index} wrote no summary: {done.stderr[-2000:]}")
        dirs.append(run_dir)
    return dirs


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_rig_up",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="rig up runs in a row")
    parser.add_argument("--summaries", nargs="+", metavar="DIR",
                        help="read these run directories instead of running")
    add_output_option(parser)
    args = parser.parse_args(argv)
    started = host()
    with tempfile.TemporaryDirectory(prefix="bench_rig_up_") as tmp:
        dirs = ([Path(d) for d in args.summaries] if args.summaries
                else run_rigs(args.runs, Path(tmp)))
        runs = [figures(d) for d in dirs]
    publish({"runs": runs, "all_held_floor": all(r["held_floor"] for r in runs),
             "all_timing_ok": all(r["timing_verdict"] == "ok" for r in runs)},
            started, "bench.bench_rig_up", argv, args.output)


if __name__ == "__main__":
    main()
