"""A ``rig up`` started as a user starts it, for tests that signal or kill its parts."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from bus.can_hub import free_port
from tests.rig_cli import REPO, loaded_host_args


def zenoh_sets(port: int | None = None) -> list[str]:
    """``--set`` arguments putting both nodes on ``tcp/127.0.0.1:<port>`` (free by default)."""
    endpoint = f'["tcp/127.0.0.1:{port or free_port()}"]'
    return ["--set", f"bus.zenoh.listen={endpoint}", "--set", f"bus.zenoh.connect={endpoint}"]


def start_rig(run_dir: Path, duration: float, sets: list[str], json_out: bool = False
              ) -> subprocess.Popen:
    """``rig up --quiet --run-dir run_dir --duration duration`` in a subprocess."""
    return subprocess.Popen(
        [sys.executable, "-m", "scripts.cli", "up", "--duration", str(duration), "--quiet",
         "--run-dir", str(run_dir), *(["--json"] if json_out else []), *loaded_host_args(),
         *sets],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_status(run_dir: Path, status: str, t_min: float, timeout: float = 300.0) -> dict:
    """The status file ``status`` once its simulated time reached ``t_min``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            data = json.loads((run_dir / status).read_text())
            if data.get("t", 0.0) >= t_min:
                return data
        except (OSError, ValueError):
            pass
        time.sleep(0.05)
    raise AssertionError(f"{status} never reached t={t_min}")


def pause_flight_computer(process: subprocess.Popen, run_dir: Path, stop_s: float,
                          t_min: float = 1.5) -> tuple[str, str]:
    """Once the flight computer reached ``t_min``, stop it (SIGSTOP) for ``stop_s`` seconds,
    continue it (SIGCONT), and :func:`finish` the rig."""
    try:
        status = wait_status(run_dir, "fc_status.json", t_min=t_min)
        os.kill(status["pid"], signal.SIGSTOP)
        time.sleep(stop_s)
        os.kill(status["pid"], signal.SIGCONT)
    finally:
        out, err = finish(process)
    return out, err


def finish(process: subprocess.Popen, timeout: float = 90.0) -> tuple[str, str]:
    """Wait for the rig to end; kill it (by its PID) if it does not."""
    try:
        return process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()


def events(path: Path) -> list[dict]:
    """Rows of an event log (``*_events.csv``)."""
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def verdict_line(table: str) -> str:
    """The closing table's ``verdict`` line."""
    return next(line for line in table.splitlines() if line.startswith("verdict"))
