"""A flight computer stopped (SIGSTOP) for seconds: the verdict names the stall and the plant's
watchdog trip, which the records hold (``fc.csv``, ``plant_events.csv``)."""

from __future__ import annotations

import json

from tests.rig_cli import start_up, zenoh_sets
from tests.rig_process import events, pause_flight_computer, verdict_line

STOP_S = 3.0


def test_a_stopped_flight_computer_is_named_in_the_verdict(tmp_path):
    run_dir = tmp_path / "stopped"
    out, _err = pause_flight_computer(start_up(run_dir, 8.0, *zenoh_sets()), run_dir, STOP_S)
    summary = json.loads((run_dir / "summary.json").read_text())
    reason, line = summary["reason"], verdict_line(out)
    trips = [e for e in events(run_dir / "plant_events.csv") if e["kind"] == "watchdog"]
    assert trips, "the plant's watchdog never tripped"
    T = summary["sample_time_s"]
    for text in (reason, line):
        assert "flight computer stalled" in text, text
        assert f"plant watchdog tripped {len(trips)} time(s)" in text, text
        assert trips[0]["detail"] in text, text
    # the stop lasted at least STOP_S: its gap is named with at least that many samples
    missed = summary["timing"]["fc_sample"]["skipped_samples"]
    assert missed >= STOP_S / T - 1 and f"{missed} sample(s) missed" in reason, reason
