"""A real-time node wakes about once per frame or period while it waits, never on a polling
tick, and its memory is locked.

A real ``rig up``: the timing threads' voluntary context switches (each one a sleep or a
blocking receive that ended) are read from ``/proc`` over a stretch of the run and divided by
the plant steps run meanwhile.  Polling every 0.2 ms made it about five per step in each node.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from tests.rig_cli import finish, start_up, wait_status, zenoh_sets


def voluntary_switches(pid: int) -> int:
    """``voluntary_ctxt_switches`` of the main thread of ``pid``."""
    status = Path(f"/proc/{pid}/task/{pid}/status").read_text()
    return int(status.split("voluntary_ctxt_switches:")[1].split()[0])


def test_timing_threads_wake_once_per_frame_or_step_and_lock_memory(tmp_path):
    run_dir = tmp_path / "run"
    rig = start_up(run_dir, 5.0, *zenoh_sets())
    try:
        plant = wait_status(run_dir, "plant_status.json", 1.0)
        fc = wait_status(run_dir, "fc_status.json", 1.0)
        before = {p: voluntary_switches(p) for p in (plant["pid"], fc["pid"])}
        k0 = json.loads((run_dir / "plant_status.json").read_text())["k"]
        time.sleep(1.5)
        after = {p: voluntary_switches(p) for p in (plant["pid"], fc["pid"])}
        k1 = json.loads((run_dir / "plant_status.json").read_text())["k"]
    finally:
        out, err = finish(rig)
    assert rig.returncode == 0, err
    steps = k1 - k0
    assert steps >= 100, (k0, k1)  # the plant ran meanwhile (at any speed)
    per_step = {role: (after[p] - before[p]) / steps
                for role, p in (("plant", plant["pid"]), ("flight_computer", fc["pid"]))}
    # the plant sleeps once per step; the flight computer is woken by each sensor frame
    # (one per plant step) and its own waits; a little slack for GIL hand-overs
    assert per_step["plant"] <= 2.0, per_step
    assert per_step["flight_computer"] <= 2.5, per_step
    summary = json.loads((run_dir / "summary.json").read_text())
    for role in ("plant", "flight_computer"):
        sched = summary["scheduling"][role]
        assert sched["memory_locked"] is True, sched
