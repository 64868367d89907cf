"""The one way the tests start the rig's processes: ``rig`` as a user runs it, or a node.

Every ``rig up`` (in any form: a whole rig, ``--external-nodes``, ``--node ROLE``) and every
node process (``python -m plant_sim``, ``python -m flight_computer``) a test starts gets the
loaded-host settings (:data:`LOADED_HOST_SETS`) first, so the test's own ``--set`` arguments,
which come after them, still win.  Waits for a running rig's status files allow
:data:`STATUS_WAIT_S`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from bus.ports import free_port

REPO = Path(__file__).resolve().parents[1]
"""The checkout's root directory."""
LOADED_HOST_SETS = ("rig.start_timeout_s=180", "bus.lockstep.peer_timeout_s=180")
"""Overrides of every rig a test starts: on a loaded host (a CPU hog on each core beside the
other work) a node can take longer than the default start timeout (and in lockstep the flight
computer longer than the plant's peer timeout) to import, load its design and open its
transport.  What the tests check never depends on how long that took."""
STATUS_WAIT_S = 300.0
"""Longest wait for a running rig's status file (a node's start on a loaded host) [s]."""
NODE_MODULES = ("plant_sim", "flight_computer", "tests.held_command_fc")
"""The node processes a test may start on their own (``python -m MODULE``)."""


def loaded_host_args() -> list[str]:
    """:data:`LOADED_HOST_SETS` as ``--set`` arguments."""
    return [arg for text in LOADED_HOST_SETS for arg in ("--set", text)]


def zenoh_endpoint_sets(port: int | None = None) -> list[str]:
    """``key=value`` texts putting every role on ``tcp/127.0.0.1:<port>`` (free by default)."""
    endpoint = f'["tcp/127.0.0.1:{port or free_port()}"]'
    return [f"bus.zenoh.listen={endpoint}", f"bus.zenoh.connect={endpoint}"]


def zenoh_sets(port: int | None = None) -> list[str]:
    """:func:`zenoh_endpoint_sets` as ``--set`` arguments."""
    return [arg for text in zenoh_endpoint_sets(port) for arg in ("--set", text)]


def rig_command() -> list[str]:
    """The installed ``rig`` console script (or ``python -m scripts.cli`` without one)."""
    rig = Path(sys.executable).with_name("rig")
    return [str(rig)] if rig.exists() else [sys.executable, "-m", "scripts.cli"]


def _rig_argv(args: tuple[str, ...]) -> list[str]:
    """``rig ARGS``, with the loaded-host settings right after ``up``."""
    if args and args[0] == "up":
        return [*rig_command(), "up", *loaded_host_args(), *args[1:]]
    return [*rig_command(), *args]


def _node_argv(module: str, args: tuple[str, ...]) -> list[str]:
    """``python -m MODULE ARGS`` of a node, with the loaded-host settings first."""
    if module not in NODE_MODULES:
        raise ValueError(f"not a node module: {module!r}; choose from {list(NODE_MODULES)}")
    return [sys.executable, "-m", module, *loaded_host_args(), *args]


def _env(env: dict | None) -> dict:
    return {**os.environ, "MPLBACKEND": "Agg", **(env or {})}


def run_rig(*args: str, check: bool = True, timeout: float = 300, cwd: str | Path = REPO,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the installed ``rig`` console script in a subprocess (as a user would), in ``cwd``."""
    result = subprocess.run(_rig_argv(args), capture_output=True, text=True, timeout=timeout,
                            cwd=cwd, env=_env(env))
    if check and result.returncode != 0:
        raise AssertionError(f"rig {' '.join(args)} failed ({result.returncode}):\n{result.stderr}")
    return result


def start_rig(*args: str, cwd: str | Path = REPO, env: dict | None = None,
              prefix: Sequence[str] = (), **popen) -> subprocess.Popen:
    """``rig ARGS`` in the background (text pipes for stdout and stderr unless ``popen``
    says otherwise: any :class:`subprocess.Popen` keyword), after ``prefix`` (a command
    that runs it elsewhere: another network or time namespace)."""
    options = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, **popen}
    return subprocess.Popen([*prefix, *_rig_argv(args)], cwd=cwd, env=_env(env), **options)


def start_up(run_dir: Path, duration: float, *args: str, json_out: bool = False,
             env: dict | None = None, **popen) -> subprocess.Popen:
    """``rig up --quiet --run-dir RUN_DIR --duration DURATION [--json] ARGS`` in the
    background (:func:`start_rig`)."""
    return start_rig("up", "--quiet", "--run-dir", str(run_dir), "--duration", str(duration),
                     *(["--json"] if json_out else []), *args, env=env, **popen)


def run_node(module: str, *args: str, timeout: float = 120, cwd: str | Path = REPO,
             env: dict | None = None) -> subprocess.CompletedProcess:
    """Run one node process, ``python -m MODULE ARGS`` (:data:`NODE_MODULES`), to its end."""
    return subprocess.run(_node_argv(module, args), capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=_env(env))


def wait_status(run_dir: Path, status: str, t_min: float,
                timeout: float = STATUS_WAIT_S) -> dict:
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


def wait_listening(run_dir: Path, process: subprocess.Popen,
                   timeout: float = STATUS_WAIT_S) -> None:
    """Wait until the rig's plant has its transport open (``plant_status.json`` exists)."""
    deadline = time.monotonic() + timeout
    while not (run_dir / "plant_status.json").exists():
        if process.poll() is not None:
            raise AssertionError(f"rig up ended before its plant listened:\n"
                                 f"{process.stderr.read()}")
        if time.monotonic() > deadline:
            raise AssertionError(f"no plant status in {run_dir} within {timeout} s")
        time.sleep(0.05)


def finish(process: subprocess.Popen, timeout: float = 90.0) -> tuple[str, str]:
    """Wait for a background rig to end; kill it (by its PID) if it does not."""
    try:
        return process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
