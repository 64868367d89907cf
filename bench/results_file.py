"""The JSON a benchmark prints, stamped with when, where and how it ran, and ``--output``.

A committed result (``bench/results/<name>.json``) must say what produced it: the UTC time,
the host (name, CPU model, CPUs, load average at the start and at the end: the machine is
shared) and the command line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor()


def host() -> dict:
    """Name, CPU model, CPU count and the 1-minute load average of this machine."""
    return {"name": platform.node(), "cpu": _cpu_model(), "cpus": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2)}


def add_output_option(parser: argparse.ArgumentParser) -> None:
    """``--output FILE``: also write the stamped JSON there."""
    parser.add_argument("--output", "-o", metavar="FILE",
                        help="also write the JSON (with date, host and command) to FILE")


def publish(figures: dict, started: dict, module: str, argv: list[str] | None,
            output: str | None) -> None:
    """Print ``figures`` stamped with ``started`` (:func:`host` taken at the start), the host
    at the end, the UTC date and the command, as one JSON line; write it to ``output`` too.

    Raises
    ------
    SystemExit
        ``output`` cannot be written (one line naming it; the JSON is printed before).
    """
    args = sys.argv[1:] if argv is None else argv
    stamped = {**figures, "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "host": {**started, "load_average_1min_end": host()["load_average_1min"]},
               "command": shlex.join(["python", "-m", module, *args])}
    print(json.dumps(stamped), flush=True)
    if output:
        path = Path(output)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(stamped, indent=2) + "\n")
        except OSError as exc:
            raise SystemExit(f"--output {path}: cannot be written: {exc.strerror}") from None
