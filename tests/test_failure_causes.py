"""A failure names the failing part and its cause in the closing table's verdict line, and
every event log says what happened (never ``completed``).

Real ``rig up`` subprocesses: the Zenoh port taken by a plain listener, the CAN hub killed
mid-run by its PID, the CAN hub's port taken by another program.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket

import pytest

from bus.ports import free_port
from tests.rig_cli import finish, start_up, wait_status, zenoh_sets
from tests.rig_process import events, verdict_line


@pytest.fixture
def listener():
    """A plain TCP listener on a free port of 127.0.0.1 (another program holding it)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    yield sock.getsockname()[1]
    sock.close()


def kinds(path) -> list[str]:
    return [e["kind"] for e in events(path)]


@pytest.mark.slow
def test_zenoh_port_taken_names_the_plant_and_the_cause(tmp_path, listener):
    run_dir = tmp_path / "zenoh-taken"
    process = start_up(run_dir, 3.0, *zenoh_sets(listener))
    out, err = finish(process)
    assert process.returncode == 1, err
    line = verdict_line(out)
    print(line)
    assert line.startswith("verdict   failed: plant failed (exit code 1) at t=0.000 s: "
                           "zenoh:"), line
    assert "Address already in use" in line and f"127.0.0.1:{listener}" in line
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["ended_by"]["part"] == "plant" and summary["exit_code"] == 1
    end = events(run_dir / "plant_events.csv")[-1]
    assert end["kind"] == "end" and end["detail"].startswith("error: zenoh: cannot open")
    assert "Address already in use" in end["detail"]
    # the flight computer is not started against a plant that could not open its port
    assert "flight_computer_started" not in kinds(run_dir / "rig_events.csv")
    assert kinds(run_dir / "rig_events.csv")[-2:] == ["plant_ended", "verdict"]


@pytest.mark.slow
def test_killed_can_hub_is_named_and_the_nodes_say_they_failed(tmp_path):
    run_dir = tmp_path / "hub-killed"
    process = start_up(run_dir, 20.0, "--set", "bus.transport=can",
                       "--set", f"bus.can.hub_port={free_port()}")
    try:
        wait_status(run_dir, "fc_status.json", t_min=1.5)
        started = next(e for e in events(run_dir / "rig_events.csv")
                       if e["kind"] == "hub_started")
        hub_pid = int(re.match(r"pid (\d+)", started["detail"]).group(1))
        assert hub_pid not in (process.pid, os.getpid())
        os.kill(hub_pid, signal.SIGKILL)
    finally:
        out, err = finish(process)
    assert process.returncode == 1, err
    line = verdict_line(out)
    print(line)
    assert line.startswith(f"verdict   failed: CAN hub process (pid {hub_pid}, "), line
    assert "killed by SIGKILL at t=" in line
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["ended_by"]["part"] == "hub" and summary["verdict"] == "failed"
    assert summary["sim_time_s"]["plant"] < 15.0  # aborted, not run to its end
    assert "hub_failed" in kinds(run_dir / "rig_events.csv")
    for log in ("plant_events.csv", "fc_events.csv"):
        end = events(run_dir / log)[-1]
        assert end["kind"] == "end", log
        # an exception of the CAN library is "failed: <cause>"; a node stopped by the rig
        # after the hub's death says so; never "completed" with an empty reason
        assert end["detail"].split(":")[0] in ("failed", "error", "stopped", "aborted"), end
        assert not end["detail"].startswith("completed"), end
        assert end["detail"].split(":", 1)[1].strip(), end


@pytest.mark.slow
def test_hub_port_taken_by_another_program_is_not_mistaken_for_the_hub(tmp_path, listener):
    run_dir = tmp_path / "hub-taken"
    process = start_up(run_dir, 3.0, "--set", "bus.transport=can",
                       "--set", f"bus.can.hub_port={listener}")
    out, err = finish(process)
    assert process.returncode == 1, err
    line = verdict_line(out)
    print(line)
    assert line == (f"verdict   failed: CAN hub did not start: CAN hub port 127.0.0.1:{listener} "
                    f"is taken by another program (Address already in use); stop it or choose "
                    f"another bus.can.hub_port"), line
    # the scheduling choice made before anything starts, then the hub's failure and the verdict
    log = [e for e in events(run_dir / "rig_events.csv") if not e["kind"].startswith("fifo_")]
    assert [e["kind"] for e in log] == ["hub_failed", "verdict"]
    assert "taken by another program" in log[0]["detail"]
    assert not (run_dir / "plant_events.csv").exists()  # no node joined a foreign server


def test_an_exception_of_the_can_library_ends_the_node_with_failed(tmp_path):
    """The plant waits for its start on a real python-can-remote hub; the hub is killed: the
    CAN library's exception ends the node ``failed: <cause>``, never ``completed``."""
    import threading
    import time

    from bus.can_hub import CanHub
    from bus.runtime.records import plain_text
    from config import load_config
    from config.scenario_catalog import load_scenario
    from plant_sim.node import PlantNode

    with CanHub(port=free_port()) as hub:
        cfg = load_config(overrides=[
            "bus.transport=can", f"bus.can.hub_port={hub.port}", "rig.start_timeout_s=20",
            "rig.scheduling.fifo=false", "rig.scheduling.plant_cpus=[]"])
        node = PlantNode(cfg, load_scenario("perturbation"), tmp_path, 1.0)
        report: dict = {}
        thread = threading.Thread(target=lambda: report.update(node.run()))
        thread.start()
        deadline = time.monotonic() + 30.0
        while not (tmp_path / "plant_status.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)  # the transport is open
        os.kill(hub.pid, signal.SIGKILL)
        thread.join(30.0)
    assert not thread.is_alive()
    print(report["reason"])
    assert report["verdict"] == "failed"
    assert re.match(r"\w+(Error|Exception|Closed)\w*: ", report["reason"]), report["reason"]
    end = events(tmp_path / "plant_events.csv")[-1]
    assert end["kind"] == "end" and end["detail"] == plain_text(f"failed: {report['reason']}")
