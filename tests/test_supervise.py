"""``rig up --external-nodes`` and ``rig up --node ROLE`` (the compose services) as processes
on this host: the handshake through the runs directory, the judging, a killed node."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bus.can_hub import free_port
from bus.status_file import write_json_atomic
from scripts.supervise import EXIT_FILES, process_start_boot_s, wait_for_announcement

RIG = [sys.executable, "-m", "scripts.cli", "up"]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([*RIG, *args], stdout=subprocess.PIPE, stderr=log.open("w"),
                            stdin=subprocess.DEVNULL, text=True)


def _rig(tmp_path: Path, supervisor_args: list[str]) -> tuple[subprocess.Popen, dict]:
    port = free_port()
    common = ["--set", f"rig.runs_dir={tmp_path / 'runs'}"]
    nodes = {role: _start(["--node", role, *common], tmp_path / f"{role}.log")
             for role in ("plant", "flight_computer")}
    supervisor = _start(["--external-nodes", "--json", "--quiet", *common,
                         "--set", f'bus.zenoh.listen=["tcp/127.0.0.1:{port}"]',
                         "--set", f'bus.zenoh.connect=["tcp/127.0.0.1:{port}"]',
                         *supervisor_args], tmp_path / "rig.log")
    return supervisor, nodes


def test_a_node_waits_for_an_announcement_newer_than_itself(tmp_path):
    """A stale announcement (an earlier run's, left by a killed supervisor) is ignored."""
    design = tmp_path / "design.json"
    design.write_text("{}")
    path = tmp_path / ".run-rig0.json"
    write_json_atomic(path, {"run_dir": str(tmp_path), "design": str(design),
                             "announced_boot_s": 1.0})
    since = process_start_boot_s()
    stop: list[str] = []
    timer = threading.Timer(1.0, stop.append, ["test"])
    timer.start()
    assert wait_for_announcement(path, since, stop) is None
    fresh = {"run_dir": str(tmp_path), "design": str(design),
             "announced_boot_s": time.clock_gettime(time.CLOCK_BOOTTIME)}
    write_json_atomic(path, fresh)
    assert wait_for_announcement(path, since, []) == fresh


@pytest.mark.slow
def test_supervisor_judges_nodes_it_did_not_start(tmp_path):
    """The supervisor's summary has the nodes' exits (from their exit records) and verdict."""
    supervisor, nodes = _rig(tmp_path, ["--lockstep", "--duration", "2", "--scenario", "probe"])
    out, _ = supervisor.communicate(timeout=300)
    codes = {role: node.wait(timeout=60) for role, node in nodes.items()}
    summary = json.loads(out)
    print(json.dumps({k: summary[k] for k in ("verdict", "reason", "processes")}))
    assert supervisor.returncode == 0, (tmp_path / "rig.log").read_text()
    assert codes == {"plant": 0, "flight_computer": 0}
    assert summary["verdict"] == "stable" and summary["mode"] == "lockstep"
    assert summary["processes"] == {role: {"returncode": 0, "signal": None, "by_runner": False}
                                    for role in EXIT_FILES}
    run_dir = Path(summary["run_dir"])
    assert (run_dir / "summary.json").exists() and (run_dir / "design.json").exists()
    assert not (tmp_path / "runs" / ".run-rig0.json").exists()  # the announcement is withdrawn


@pytest.mark.slow
def test_a_killed_node_container_aborts_the_run(tmp_path):
    """SIGKILL of a node's container (wrapper and node at once): ``failed``, naming it."""
    supervisor, nodes = _rig(tmp_path, ["--duration", "60", "--scenario", "probe"])
    status = None
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        found = list((tmp_path / "runs").glob("*/plant_status.json"))
        status = json.loads(found[0].read_text()) if found else None
        if status and status.get("t", 0) > 0.5:
            break
        time.sleep(0.2)
    assert status, "the plant never ran"
    os.kill(status["pid"], signal.SIGKILL)
    nodes["plant"].kill()
    started = time.monotonic()
    out, _ = supervisor.communicate(timeout=120)
    nodes["flight_computer"].wait(timeout=60)
    nodes["plant"].wait(timeout=10)
    summary = json.loads(out)
    print(summary["verdict"], summary["reason"],
          f"noticed after {time.monotonic() - started:.1f} s")
    assert supervisor.returncode == 1
    assert summary["verdict"] == "failed"
    assert summary["reason"].startswith("plant container stopped reporting")
    assert summary["processes"]["plant"]["lost"]
