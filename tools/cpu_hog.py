"""A CPU hog: one busy process at normal priority on each CPU, beside a command or alone.

``python -m tools.cpu_hog -- COMMAND ...`` runs COMMAND with the hog beside it and exits with
its exit code; without a command the hog runs until SIGINT or SIGTERM (or ``--duration``).
Each hog is pinned to its CPU and ends by itself when this process is gone, so none is left
behind even after a SIGKILL.  Real-time tests must pass with it beside them.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import subprocess
import sys
import threading

CHECK_EVERY = 1_000_000
"""Loop iterations between two looks at whether the parent is still there."""


def spin(cpu: int, parent: int) -> None:
    """Busy-loop on ``cpu`` at the default (normal) priority while ``parent`` lives."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent ends the hogs, by SIGTERM
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.sched_setaffinity(0, {cpu})
    while os.getppid() == parent:
        for _ in range(CHECK_EVERY):
            pass


def start(cpus: list[int]) -> list[multiprocessing.Process]:
    """One started hog process per CPU of ``cpus``."""
    context = multiprocessing.get_context("fork")
    hogs = [context.Process(target=spin, args=(cpu, os.getpid()), daemon=True,
                            name=f"cpu-hog-{cpu}") for cpu in cpus]
    for hog in hogs:
        hog.start()
    return hogs


def stop(hogs: list[multiprocessing.Process]) -> None:
    """End the hogs (by their own PIDs) and reap them."""
    for hog in hogs:
        if hog.is_alive():
            hog.terminate()
    for hog in hogs:
        hog.join()


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m tools.cpu_hog", description=__doc__.split(
        "\n")[0])
    available = sorted(os.sched_getaffinity(0))
    parser.add_argument("--cpus", type=int, nargs="+", default=available, metavar="CPU",
                        help=f"CPUs to load, one hog each (default: all, {available})")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="without a command: stop after S seconds (default: at a signal)")
    parser.add_argument("command", nargs=argparse.REMAINDER,
                        help="after '--': the command to run beside the hog")
    args = parser.parse_args(argv)
    if args.command[:1] == ["--"]:
        args.command = args.command[1:]
    unknown = sorted(set(args.cpus) - set(available))
    if unknown:
        parser.error(f"--cpus {unknown}: not CPUs this process may use ({available})")
    if args.duration is not None and args.duration <= 0:
        parser.error(f"--duration {args.duration}: must be > 0")
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the hog (see the module); the exit code is the command's, else 0."""
    args = parse(argv)
    ended = threading.Event()
    child: list[subprocess.Popen] = []

    def on_signal(signum, _frame) -> None:
        ended.set()
        for process in child:
            process.send_signal(signum)

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    hogs = start(args.cpus)
    print(f"cpu_hog: {len(hogs)} busy process(es) on CPU(s) {args.cpus}", file=sys.stderr)
    try:
        if not args.command:
            ended.wait(args.duration)
            return 0
        try:
            child.append(subprocess.Popen(args.command))
        except OSError as exc:
            print(f"cpu_hog: cannot run {args.command[0]!r}: {exc.strerror}", file=sys.stderr)
            return 127
        code = child[0].wait()
        return 128 - code if code < 0 else code  # killed by a signal: 128 + its number
    finally:
        stop(hogs)


if __name__ == "__main__":
    sys.exit(main())
