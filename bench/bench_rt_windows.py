"""Real-time tail of the default ``rig up`` against the host's own (issue 15, goal 5).

The host's stalls vary from hour to hour, so the rig is judged against a bare loop measured
in the same run, on the same CPU: ``--windows`` pairs of windows of ``--window-s`` seconds
alternate

* **bare**: a sleep-then-spin loop at the plant's step h (:class:`bus.runtime.clock.DeadlineClock`,
  ``rig.scheduling.spin_s``) in its own process, with the plant's scheduling
  (``SCHED_FIFO`` at ``rig.scheduling.priority`` when permitted, ``plant_cpus``), doing
  nothing else;
* **rig**: a default ``rig up`` of ``--window-s`` simulated seconds (both nodes, the
  supervisor and its status line; only free ports are chosen), whose plant-step lateness
  and missed deadlines come from its ``summary.json``.

A rig window passes when its overrun fraction is at most the bare window's before it plus
0.1 percentage point and its lateness p99 is at most ``max(0.3 ms, 1.5 x`` the bare p99);
the goal is met when every window passes.  p99.9 and the maximum of both are reported.

Run: ``python -m bench.bench_rt_windows [--windows 5] [--window-s 30]`` (one JSON line; also
part of ``rig bench``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bus.runtime.clock import NS, DeadlineClock
from bus.runtime.os_scheduling import apply_scheduling
from bus.runtime.stats import LatenessStats
from config import load_config

ROOT = Path(__file__).resolve().parents[1]
GOAL = {"overrun_margin": 1e-3, "p99_floor_s": 3e-4, "p99_ratio": 1.5,
        "text": "rig overruns <= bare + 0.1 percentage point and rig lateness p99 <= "
                "max(0.3 ms, 1.5 x bare p99), in every window"}
FIGURES = ("count", "overruns", "overrun_fraction", "p50_s", "p99_s", "p999_s", "max_s")


def bare_loop(duration_s: float, overrides: list[str] = ()) -> dict:
    """Run the bare loop for ``duration_s`` with the plant's scheduling; its timing figures."""
    cfg = load_config(None, list(overrides))
    sched, h = cfg.rig.scheduling, cfg.simulation.plant_step_s
    scheduling = apply_scheduling(sched.fifo, sched.priority, sched.plant_cpus)
    stats = LatenessStats(h)
    clock = DeadlineClock(h, sched.spin_s)
    clock.start_ns = time.monotonic_ns() + 10 * clock.period_ns
    for k in range(round(duration_s / h)):
        lateness = clock.wait_until(clock.deadline_ns(k)) / NS
        stats.add(lateness, clock.missed and k > 0)
    return {**_figures(stats.summary()), "scheduling": scheduling}


def _figures(step: dict) -> dict:
    return {key: step.get(key) for key in FIGURES}


def _bare_window(duration_s: float, overrides: list[str]) -> dict:
    """The bare loop in its own process (as a node is): its JSON line."""
    sets = [arg for text in overrides for arg in ("--set", text)]
    result = subprocess.run([sys.executable, "-m", "bench.bench_rt_windows", "--bare",
                             repr(duration_s), *sets], cwd=ROOT, capture_output=True, text=True,
                            timeout=duration_s + 60.0, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"bare loop failed: {result.stderr.strip()[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def _rig_window(root: Path, index: int, duration_s: float, overrides: list[str]) -> dict:
    """A default ``rig up`` (free ports, status line to a file); its plant-step figures."""
    from scripts.rig_options import UpOptions
    from scripts.rig_runner import run_rig

    run_dir = root / f"rig{index}"
    run_dir.mkdir(parents=True)
    with (run_dir / "status_line.txt").open("w") as stream:
        summary = run_rig(UpOptions(overrides=["bus.free_ports=true", *overrides],
                                    duration_s=duration_s,
                                    run_dir=str(run_dir), status=True), stream=stream)
    step = summary["timing"]["plant_step"]
    return {**_figures(step), "verdict": summary["verdict"], "reason": summary["reason"],
            "timing_verdict": summary["timing_verdict"],
            "scheduling": {role: (s or {}).get("policy") for role, s in
                           summary["scheduling"].items()}}


def judge(bare: dict, rig: dict) -> dict:
    """Whether one rig window meets the goal against its bare window, and the limits."""
    overrun_limit = (bare["overrun_fraction"] or 0.0) + GOAL["overrun_margin"]
    p99_limit = max(GOAL["p99_floor_s"], GOAL["p99_ratio"] * (bare["p99_s"] or 0.0))
    fraction, p99 = rig["overrun_fraction"], rig["p99_s"]
    ok_overruns = fraction is not None and fraction <= overrun_limit
    ok_p99 = p99 is not None and p99 <= p99_limit
    return {"overrun_limit": overrun_limit, "p99_limit_s": p99_limit,
            "overruns_ok": ok_overruns, "p99_ok": ok_p99, "met": ok_overruns and ok_p99}


def measure(windows: int, window_s: float, overrides: list[str] = ()) -> dict:
    """Alternate ``windows`` bare and rig windows; figures per window and the verdict."""
    rows = []
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_rt_windows_") as tmp:
        for index in range(windows):
            bare = _bare_window(window_s, list(overrides))
            rig = _rig_window(Path(tmp), index, window_s, list(overrides))
            rows.append({"window": index, "bare": bare, "rig": rig, **judge(bare, rig)})
            print(f"window {index}: bare {_text(bare)} | rig {_text(rig)} | "
                  f"{'met' if rows[-1]['met'] else 'MISSED'}", file=sys.stderr, flush=True)
    passed = sum(row["met"] for row in rows)
    return {"windows": windows, "window_s": window_s, "overrides": list(overrides),
            "wall_s": time.monotonic() - started,
            "load_average": os.getloadavg(), "goal": GOAL, "per_window": rows,
            "windows_passed": passed, "met": {"rig_within_bare_every_window": passed == windows},
            "worst": {side: {"p999_s": max(r[side]["p999_s"] or 0.0 for r in rows),
                             "max_s": max(r[side]["max_s"] or 0.0 for r in rows),
                             "overrun_fraction": max(r[side]["overrun_fraction"] or 0.0
                                                     for r in rows)}
                      for side in ("bare", "rig")}}


def _text(figures: dict) -> str:
    return (f"{figures['overruns']} overruns ({(figures['overrun_fraction'] or 0):.3%}) "
            f"p99 {(figures['p99_s'] or 0) * 1e3:.3f} ms p99.9 "
            f"{(figures['p999_s'] or 0) * 1e3:.3f} ms max {(figures['max_s'] or 0) * 1e3:.2f} ms")


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, measure, print one JSON line."""
    parser = argparse.ArgumentParser(prog="python -m bench.bench_rt_windows",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--windows", type=int, default=5, help="window pairs (default 5)")
    parser.add_argument("--window-s", type=float, default=30.0, help="seconds per window")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override for both sides (not the default goal run)")
    parser.add_argument("--bare", type=float, metavar="S", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.bare is not None:
        print(json.dumps(bare_loop(args.bare, args.set)))
        return 0
    if args.windows < 1 or args.window_s <= 0:
        parser.error("--windows must be >= 1 and --window-s > 0")
    print(json.dumps(measure(args.windows, args.window_s, args.set)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
