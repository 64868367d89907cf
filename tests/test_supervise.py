"""``rig up --external-nodes`` and ``rig up --node ROLE`` (the compose services) as processes
on this host: the handshake through the runs directory, the judging, a killed node, the
MAVLink bridge as a service, the port claims given back after a run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from bus.ports import active_runs, free_port
from bus.status_file import write_json_atomic
from scripts.rig.rig_options import UpOptions
from scripts.rig.supervise import (
    EXIT_FILES,
    STOP_FILE,
    process_start_boot_s,
    supervise,
    wait_for_announcement,
)
from tests.rig_cli import LOADED_HOST_SETS, STATUS_WAIT_S, start_rig, zenoh_endpoint_sets
from tests.test_telemetry import free_udp_port, ground_station


def _start(args: list[str], log: Path, **popen) -> subprocess.Popen:
    """``rig up ARGS`` in the background, its stderr in ``log``."""
    return start_rig("up", *args, stderr=log.open("w"), stdin=subprocess.DEVNULL, **popen)


def _zenoh_sets(port: int) -> list[str]:
    return [*zenoh_endpoint_sets(port), *LOADED_HOST_SETS]


def _start_nodes(tmp_path: Path, roles=("plant", "flight_computer"), extra=None,
                 tag: str = "") -> dict:
    """``rig up --node ROLE`` processes (``extra``: role -> more arguments), each with its
    node in a process group of its own, as in a container of its own."""
    common = ["--set", f"rig.runs_dir={tmp_path / 'runs'}"]
    return {role: _start(["--node", role, *common, *(extra or {}).get(role, [])],
                         tmp_path / f"{role}{tag}.log", start_new_session=True)
            for role in roles}


def _rig(tmp_path: Path, supervisor_args: list[str], roles=("plant", "flight_computer"),
         extra=None) -> tuple[subprocess.Popen, dict]:
    nodes = _start_nodes(tmp_path, roles, extra)
    sets = [a for text in _zenoh_sets(free_port()) for a in ("--set", text)]
    supervisor = _start(["--external-nodes", "--json", "--quiet", "--set",
                         f"rig.runs_dir={tmp_path / 'runs'}", *sets, *supervisor_args],
                        tmp_path / "rig.log")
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
    """The supervisor's summary has the nodes' exits (from their exit records) and verdict;
    once they ended, what it does not wait for is asked to stop."""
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
    assert (run_dir / STOP_FILE).exists()


@pytest.mark.slow
def test_the_dashboard_service_runs_the_announced_run_and_ends_on_the_stop_request(tmp_path):
    """``rig up --node dashboard`` runs the announced run's dashboard, which reads its bus; the
    run is stopped (SIGINT to the supervisor) once it did, however long a loaded host took to
    start it, and the dashboard ends on the stop request with 0."""
    supervisor, nodes = _rig(tmp_path, ["--duration", "600", "--scenario", "probe"],
                             ("plant", "flight_computer", "dashboard"),
                             {"dashboard": ["--set", f"dashboard.port={free_port()}"]})
    try:
        deadline, status = time.monotonic() + STATUS_WAIT_S, {}
        while time.monotonic() < deadline and not status.get("rows"):
            found = list((tmp_path / "runs").glob("*/dashboard_status.json"))
            status = json.loads(found[0].read_text() or "{}") if found else {}
            time.sleep(0.5)
        assert status.get("rows"), (tmp_path / "dashboard.log").read_text()
        supervisor.send_signal(signal.SIGINT)
        supervisor.communicate(timeout=300)
        codes = {role: node.wait(timeout=60) for role, node in nodes.items()}
    finally:
        for process in (supervisor, *nodes.values()):
            if process.poll() is None:
                process.kill()
    assert codes.pop("dashboard") == 0, (tmp_path / "dashboard.log").read_text()
    run_dir = found[0].parent
    assert json.loads((run_dir / "dashboard_status.json").read_text())["final"]
    assert json.loads((run_dir / "dashboard_exit.json").read_text())["returncode"] == 0
    assert "killed?" not in (tmp_path / "dashboard.log").read_text()


@pytest.mark.slow
def test_a_killed_node_container_aborts_the_run(tmp_path):
    """SIGKILL of a node's container (wrapper and node at once): ``failed``, naming it."""
    supervisor, nodes = _rig(tmp_path, ["--duration", "60", "--scenario", "probe"])
    status = None
    deadline = time.monotonic() + STATUS_WAIT_S  # the nodes' start on a loaded host
    while time.monotonic() < deadline:
        found = list((tmp_path / "runs").glob("*/plant_status.json"))
        status = json.loads(found[0].read_text()) if found else None
        if status and status.get("t", 0) > 0.5:
            break
        time.sleep(0.2)
    assert status, "the plant never ran"
    assert os.getpgid(status["pid"]) == nodes["plant"].pid  # the container's two processes
    os.killpg(nodes["plant"].pid, signal.SIGKILL)  # at once: the wrapper records no exit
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


@pytest.mark.slow
def test_two_supervised_runs_in_a_row_on_the_same_ports(tmp_path):
    """The supervisor gives its port claims back (:mod:`bus.ports`): a second run on the same
    Zenoh port by the same process is not refused, and no claim is left after either.  (A
    bridge service, for a run announced without telemetry, ends at once with 0.)"""
    port = free_port()
    opts = UpOptions(overrides=[f"rig.runs_dir={tmp_path / 'runs'}", *_zenoh_sets(port)],
                     scenario="probe", duration_s=1.0, lockstep=True, status=False)
    for attempt in range(2):
        roles = ("plant", "flight_computer", "telemetry")
        nodes = _start_nodes(tmp_path, roles, tag=f"-{attempt}")
        try:
            summary = supervise(opts)
        finally:
            codes = {role: node.wait(timeout=120) for role, node in nodes.items()}
        print(attempt, summary["verdict"], summary["reason"], codes)
        assert summary["verdict"] == "stable" and codes["telemetry"] == 0
        assert "telemetry" not in summary
        held = [c for c in active_runs() if c.get("port") == port]
        assert not held, f"run {attempt}: the port claim outlived the run: {held}"


@pytest.mark.slow
def test_the_bridge_service_streams_and_is_reported(tmp_path):
    """``--external-nodes --telemetry`` with ``rig up --node telemetry``: a ground station
    process gets the streams; the summary has the bridge's exit and figures, as ``rig up
    --telemetry`` writes them."""
    gcs = free_udp_port()
    seen: dict = {}
    listener = threading.Thread(target=lambda: seen.update(ground_station(
        gcs, [{"wait": "ATTITUDE", "timeout": 120}, {"count": 2.0}], timeout=180)))
    listener.start()  # listening before the bridge starts
    supervisor, nodes = _rig(
        tmp_path, ["--telemetry", "--duration", "10", "--scenario", "probe"],
        roles=("plant", "flight_computer", "telemetry"),
        extra={"telemetry": ["--set", f"telemetry.gcs=udpout:127.0.0.1:{gcs}"]})
    listener.join(timeout=200)
    out, _ = supervisor.communicate(timeout=300)
    codes = {role: node.wait(timeout=60) for role, node in nodes.items()}
    summary = json.loads(out)
    counts = seen["steps"][1]["counts"]
    print(json.dumps({"counts": counts, "telemetry": summary.get("telemetry"), "codes": codes}))
    assert supervisor.returncode == 0, (tmp_path / "rig.log").read_text()
    assert summary["verdict"] == "stable", summary["reason"]
    assert seen["steps"][0]["found"] and counts.get("HEARTBEAT", 0) >= 1
    assert counts.get("ATTITUDE", 0) >= 5
    assert codes["telemetry"] == 0
    telemetry = summary["telemetry"]
    assert telemetry["process"]["returncode"] == 0, telemetry
    assert telemetry["verdict"] is not None and telemetry["rates_hz"]["attitude"] > 0
    assert telemetry["signing"]["enabled"] is False
    assert set(summary["processes"]) == set(EXIT_FILES)  # the bridge is not a node
    assert (Path(summary["run_dir"]) / "telemetry_exit.json").exists()


def test_nodes_that_ended_by_themselves_leave_a_stop_request(tmp_path):
    """Both nodes' exit records at the supervisor's first look (a short lockstep run): their
    exits are returned and what it does not wait for (the dashboard service) is asked to
    stop, not left to find the supervisor's heartbeat stale and take it for killed."""
    from types import SimpleNamespace

    from config import load_config
    from scripts.rig.supervise import _wait_for_nodes

    for name in EXIT_FILES.values():
        write_json_atomic(tmp_path / name, {"returncode": 0, "signal": None, "by_runner": False})
    run = SimpleNamespace(cfg=load_config(), run_dir=tmp_path)
    exits = _wait_for_nodes(run, UpOptions(status=False), None, [], 60.0)
    assert set(exits) == set(EXIT_FILES)
    assert json.loads((tmp_path / STOP_FILE).read_text())["reason"] == "the nodes ended"
