"""Running the ``rig`` command as a user would (a subprocess), from the tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
"""The checkout's root directory."""
LOADED_HOST_SETS = ("rig.start_timeout_s=180", "bus.lockstep.peer_timeout_s=180")
"""Overrides of every rig a test starts: on a loaded host (a CPU hog on each core beside the
other work) a node can take longer than the default start timeout (and in lockstep the flight
computer longer than the plant's peer timeout) to import, load its design and open its
transport.  What the tests check never depends on how long that took."""


def loaded_host_args() -> list[str]:
    """:data:`LOADED_HOST_SETS` as ``--set`` arguments."""
    return [arg for text in LOADED_HOST_SETS for arg in ("--set", text)]


def rig_command() -> list[str]:
    """The installed ``rig`` console script (or ``python -m scripts.cli`` without one)."""
    rig = Path(sys.executable).with_name("rig")
    return [str(rig)] if rig.exists() else [sys.executable, "-m", "scripts.cli"]


def run_rig(*args: str, check: bool = True, timeout: float = 300,
            cwd: str | Path = REPO) -> subprocess.CompletedProcess:
    """Run the installed ``rig`` console script in a subprocess (as a user would), in ``cwd``."""
    result = subprocess.run(
        [*rig_command(), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    if check and result.returncode != 0:
        raise AssertionError(f"rig {' '.join(args)} failed ({result.returncode}):\n{result.stderr}")
    return result
