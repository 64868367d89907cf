"""The node base (bus.runtime.node_base): a tiny node is only its own behaviour.

Runs in-process on python-can's virtual bus (no peer needed): pacing, status file, event
log, the run end by stop, by duration and by an error.
"""

from __future__ import annotations

import json
import os

from bus.errors import BusError
from bus.fault_injection import FAULT_ENV
from bus.fault_spec import FaultSpec
from bus.faults import FaultPlan
from bus.runtime.node_base import NodeBase
from config import load_config

VIRTUAL = ["bus.transport=can", "bus.can.interface=virtual", "bus.can.channel=node_base_test"]


class Ticker(NodeBase):
    """Counts ticks; stops itself after ``stop_after`` or fails at ``fail_at``."""

    role = "monitor"

    def __init__(self, run_dir, stop_after=None, fail_at=None, duration_s=None):
        super().__init__(load_config(None, VIRTUAL), run_dir, "ticker")
        self.ticks, self.stop_after, self.fail_at, self.duration_s = 0, stop_after, fail_at, \
            duration_s

    def on_tick(self, transport, now_s):
        self.ticks += 1
        if self.ticks == self.fail_at:
            raise BusError("ticker: the bus went away")
        if self.ticks == self.stop_after:
            self.stop.set()

    def main(self, transport, lockstep):
        self.run_paced(transport, 0.01, self.duration_s)

    def status(self):
        return {"ticks": self.ticks}


def test_stop_ends_the_run_with_final_records(tmp_path):
    report = Ticker(tmp_path, stop_after=5).run()
    assert report["verdict"] == "stopped" and "request" in report["reason"]
    assert report["ticks"] == 5 and report["k"] == 4 and report["timing"]["count"] == 5
    status = json.loads((tmp_path / "ticker_status.json").read_text())
    assert status["final"] and status["ticks"] == 5 and status["role"] == "monitor"
    events = (tmp_path / "ticker_events.csv").read_text().splitlines()
    assert events[0] == "t,mono_s,kind,detail" and "end" in events[-1]


def test_duration_completes_and_an_error_is_the_verdict(tmp_path):
    done = Ticker(tmp_path / "a", duration_s=0.05).run()
    assert done["verdict"] == "completed" and done["ticks"] == 6  # k = 0 .. 5
    failed = Ticker(tmp_path / "b", fail_at=3).run()
    assert failed["verdict"] == "error" and "went away" in failed["reason"]
    assert json.loads((tmp_path / "b" / "ticker_status.json").read_text())["verdict"] == "error"


def test_a_node_puts_the_sender_faults_of_its_environment_in_its_transport(monkeypatch,
                                                                          tmp_path):
    plan = FaultPlan(FaultSpec(drop=0.5), 1, str(tmp_path / "faults"))
    monkeypatch.setenv(FAULT_ENV, plan.to_json())
    assert Ticker(tmp_path / "a", stop_after=3).run()["verdict"] == "stopped"
    status = json.loads((tmp_path / "faults" / f"faults_monitor-{os.getpid()}.json").read_text())
    assert status["final"] and status["site"] == "sender" and status["spec"]["drop"] == 0.5
    monkeypatch.delenv(FAULT_ENV)
    assert Ticker(tmp_path / "b", stop_after=3).run()["verdict"] == "stopped"
    assert len(list((tmp_path / "faults").iterdir())) == 2  # the first node's .json and .csv
