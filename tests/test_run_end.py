"""Issue 10, defect 4: a run that ends before its duration is ``interrupted``, exits 3, and
keeps its records.  Real ``rig up`` subprocesses, real signals."""

from __future__ import annotations

import json
import os
import signal

import pytest

from scripts.rig_runner import read_csv
from scripts.run_ending import EXIT_CODES
from tests.rig_process import events, finish, start_rig, verdict_line, wait_status, zenoh_sets

DURATION = 15.0


def assert_records_kept(run_dir, summary: dict, role: str = "plant") -> None:
    on_disk = json.loads((run_dir / "summary.json").read_text())
    assert on_disk["verdict"] == "interrupted"
    truth, fc = read_csv(run_dir / "truth.csv"), read_csv(run_dir / "fc.csv")
    assert len(truth["t"]) > 0 and len(fc["t"]) > 0
    assert summary["recorded_until_s"]["plant"] > 1.0
    assert summary["recorded_until_s"]["flight_computer"] < DURATION - 1.0


@pytest.mark.slow
def test_ctrl_c_interrupts_with_the_signal_and_time_reached(tmp_path):
    run_dir = tmp_path / "sigint"
    process = start_rig(run_dir, DURATION, zenoh_sets())
    reached = wait_status(run_dir, "fc_status.json", t_min=3.0)["t"]
    process.send_signal(signal.SIGINT)
    out, err = finish(process)
    assert process.returncode == EXIT_CODES["interrupted"] == 3, err
    line = verdict_line(out)
    print(line)
    assert line.startswith("verdict   interrupted: rig up interrupted by SIGINT at t="), line
    summary = json.loads((run_dir / "summary.json").read_text())
    ended = summary["ended_by"]
    assert ended["part"] == "runner" and ended["cause"] == "interrupted by SIGINT"
    assert reached <= ended["t_s"] < DURATION - 1.0
    assert f"t={ended['t_s']:.3f} s of {DURATION:.3f} s" in line
    assert summary["exit_code"] == 3
    assert_records_kept(run_dir, summary)
    kinds = [e["kind"] for e in events(run_dir / "rig_events.csv")]
    assert "signal" in kinds and kinds[-1] == "verdict"


@pytest.mark.slow
def test_a_node_stopped_early_interrupts_the_run_and_is_named(tmp_path):
    run_dir = tmp_path / "fc-term"
    process = start_rig(run_dir, DURATION, zenoh_sets(), json_out=True)
    status = wait_status(run_dir, "fc_status.json", t_min=2.0)
    os.kill(status["pid"], signal.SIGTERM)  # the flight computer alone, by its PID
    out, err = finish(process)
    assert process.returncode == 3, err
    summary = json.loads(out)
    print(summary["reason"])
    assert summary["verdict"] == "interrupted"
    assert summary["reason"].startswith("flight computer stopped early: stopped by SIGTERM at "
                                        "t="), summary["reason"]
    assert summary["ended_by"]["part"] == "flight_computer"
    assert status["t"] <= summary["ended_by"]["t_s"] < DURATION - 1.0
    # the plant got the flight computer's stop long before the end: not "completed"
    plant = summary["node_verdicts"]["plant"]
    assert plant["verdict"] == "interrupted", plant
    assert "before the end" in plant["reason"]
    assert events(run_dir / "plant_events.csv")[-1]["detail"].startswith("interrupted: ")
    assert_records_kept(run_dir, summary)
