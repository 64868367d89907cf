"""What the tests do to a running rig's parts, and read from its records."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import time
from pathlib import Path

from tests.rig_cli import finish, wait_status


def pause_flight_computer(process: subprocess.Popen, run_dir: Path, stop_s: float,
                          t_min: float = 1.5) -> tuple[str, str]:
    """Once the flight computer reached ``t_min``, stop it (SIGSTOP) for ``stop_s`` seconds,
    continue it (SIGCONT), and :func:`~tests.rig_cli.finish` the rig."""
    try:
        status = wait_status(run_dir, "fc_status.json", t_min=t_min)
        os.kill(status["pid"], signal.SIGSTOP)
        time.sleep(stop_s)
        os.kill(status["pid"], signal.SIGCONT)
    finally:
        out, err = finish(process)
    return out, err


def events(path: Path) -> list[dict]:
    """Rows of an event log (``*_events.csv``)."""
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def verdict_line(table: str) -> str:
    """The closing table's ``verdict`` line."""
    return next(line for line in table.splitlines() if line.startswith("verdict"))
