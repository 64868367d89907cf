"""The bare loop with and without the CPU wake-up latency request, side by side.

``--rounds`` rounds of two windows of ``--window-s`` seconds alternate the bare
sleep-then-spin loop of :mod:`bench.bench_rt_windows` (its own process, the plant's CPU,
``SCHED_FIFO``) with ``rig.scheduling.cpu_latency_qos`` false and true
(:func:`bus.runtime.os_scheduling.hold_cpu_latency`: idle CPUs poll instead of halting).
It prints one JSON line: every window's figures and stalls by cause, the idle driver, and per
policy the mean overrun fraction and the largest lateness; ``--output FILE`` also writes it.

Run: ``python -m bench.bench_cpu_latency [--rounds 5] [--window-s 10]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.bench_rt_windows import bare_window
from bench.results_file import add_output_option, host, publish

SETTINGS = {"halt": "rig.scheduling.cpu_latency_qos=false",
            "poll": "rig.scheduling.cpu_latency_qos=true"}
"""Window name -> the override it runs with."""


def idle_driver() -> str | None:
    """The kernel's cpuidle driver (``haltpoll``, ``intel_idle``, ...; ``None``: none)."""
    path = Path("/sys/devices/system/cpu/cpuidle/current_driver")
    try:
        return path.read_text().strip()
    except OSError:
        return None


def run(rounds: int, window_s: float) -> dict:
    """The windows and their summary per setting (see the module)."""
    windows = []
    for index in range(rounds):
        for name, override in SETTINGS.items():
            figures = bare_window(window_s, [override])
            windows.append({"round": index, "setting": name, **figures})
            print(f"round {index} {name}: overruns {figures['overrun_fraction']:.3%}, "
                  f"max {figures['max_s'] * 1e3:.2f} ms", flush=True)
    summary = {}
    for name in SETTINGS:
        mine = [w for w in windows if w["setting"] == name]
        summary[name] = {
            "mean_overrun_fraction": sum(w["overrun_fraction"] for w in mine) / len(mine),
            "max_s": max(w["max_s"] for w in mine),
            "windows": len(mine)}
    better = sum(1 for index in range(rounds)
                 if windows[2 * index + 1]["overrun_fraction"]
                 <= windows[2 * index]["overrun_fraction"])
    return {"windows": windows, "summary": summary, "idle_driver": idle_driver(),
            "rounds_poll_not_worse": better, "rounds": rounds, "window_s": window_s}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_cpu_latency",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds of two windows")
    parser.add_argument("--window-s", type=float, default=10.0, help="seconds per window")
    add_output_option(parser)
    args = parser.parse_args(argv)
    started = host()
    publish(run(args.rounds, args.window_s), started, "bench.bench_cpu_latency", argv,
            args.output)


if __name__ == "__main__":
    main()
