"""The MAVLink bridge flooded by its ground station: real UDP, a pymavlink process, a real rig.

One ``rig up --telemetry`` run; the ground station (``tests/mavlink_gcs.py``) sends a burst of
300 DO_CHANGE_SPEED commands at once, then 20 000 garbage datagrams, then one valid speed
change, then a PARAM_SET of V_REF typed INT8.  Every command of the burst is answered
(accepted within the sender's budget, the rest TEMPORARILY_REJECTED and counted), only the
newest accepted set point reaches the flight computer, the garbage is counted and the valid
command after it is acknowledged, and the wrongly typed PARAM_SET is refused.  The bridge's
receive queue is made small, so the flood overflows it on any host: the kernel drops
datagrams, and the ground station sends its command again, as MAVLink's command protocol has
it, until the bridge answers.
"""

from __future__ import annotations

import pytest

from bus.runtime.records import read_csv
from bus.telemetry.intake import COMMAND_BURST
from bus.telemetry.link import mavlink
from bus.telemetry.messages import FT
from tests.test_telemetry import (
    TRIM_V,
    free_udp_port,
    ground_station,
    start_telemetry_rig,
    summary_at_end,
)

BURST = 300
GARBAGE = 20_000
SMALL_QUEUE_BYTES = 65536


@pytest.fixture(scope="module")
def flooded_bridge(tmp_path_factory):
    """One rig run whose bridge is flooded (see the module)."""
    run_dir = tmp_path_factory.mktemp("tlm-flood") / "run"
    port = free_udp_port()
    process, _ = start_telemetry_rig(run_dir, 24.0, port,
                                     sets=(f"telemetry.receive_buffer_bytes={SMALL_QUEUE_BYTES}",))
    try:
        gcs = ground_station(port, [
            {"wait": "HEARTBEAT", "timeout": 60}, {"active": 60}, {"sleep": 1.0},
            {"burst": [BURST, (TRIM_V + 3.0) * FT], "window": 5.0},
            {"garbage": GARBAGE},
            {"speed": (TRIM_V + 5.0) * FT, "timeout": 10, "retry_s": 1.0},
            {"param_set": ["V_REF", (TRIM_V + 2.0) * FT, mavlink.MAV_PARAM_TYPE_INT8]},
            {"sleep": 2.0}])
    finally:
        summary = summary_at_end(process, run_dir)
    return {"gcs": gcs, "summary": summary, "run_dir": run_dir}


def _step(gcs: dict, key: str) -> dict:
    return next(s for s in gcs["steps"] if key in s["step"])


def test_a_command_burst_is_answered_and_rate_limited(flooded_bridge):
    acks = _step(flooded_bridge["gcs"], "burst")["acks"]
    commands = flooded_bridge["summary"]["telemetry"]["commands"]
    print("acks by result", acks, "bridge", commands)
    accepted = acks.get(str(mavlink.MAV_RESULT_ACCEPTED), 0)
    limited = acks.get(str(mavlink.MAV_RESULT_TEMPORARILY_REJECTED), 0)
    dropped = _step(flooded_bridge["gcs"], "burst")["bridge_drops"]  # by the kernel meanwhile
    # every command answered or counted by the kernel as dropped: none vanished
    assert accepted + limited + dropped >= BURST and accepted + limited <= BURST
    assert 1 <= accepted <= COMMAND_BURST + 5 and limited >= BURST - COMMAND_BURST - 5 - dropped
    assert commands["rate_limited"] == limited


def test_only_the_newest_pending_set_point_is_sent(flooded_bridge):
    rows = read_csv(flooded_bridge["run_dir"] / "setpoints.csv")
    burst = (rows["accepted"] == 1) & (rows["V_ref"] > TRIM_V + 2.5) & (
        rows["V_ref"] < TRIM_V + 4.5)
    print("set points taken from the burst", rows["V_ref"][burst])
    assert 1 <= burst.sum() <= 2  # coalesced: not one per accepted command


def test_garbage_is_counted_and_a_valid_command_after_it_is_acknowledged(flooded_bridge):
    gcs_input = flooded_bridge["summary"]["telemetry"]["gcs_input"]
    speed = _step(flooded_bridge["gcs"], "speed")
    print("gcs input", gcs_input, "speed command", speed, "sent", flooded_bridge["gcs"]["sent"])
    assert gcs_input["receive_buffer_bytes"] <= 4 * SMALL_QUEUE_BYTES  # as asked, not 4 MiB
    assert gcs_input["dropped"] > 0  # the flood overflowed the queue
    assert 0 < gcs_input["garbage"] <= GARBAGE
    # every datagram the ground station sent was read by the bridge or dropped by the kernel
    assert gcs_input["datagrams"] + gcs_input["dropped"] == flooded_bridge["gcs"]["sent"]
    assert speed["ack"] is not None and speed["ack"]["result"] == mavlink.MAV_RESULT_ACCEPTED


def test_a_param_set_of_the_wrong_type_is_refused(flooded_bridge):
    value = _step(flooded_bridge["gcs"], "param_set")["value"]
    assert value == pytest.approx((TRIM_V + 5.0) * FT, abs=0.05)  # the one in force
    assert any("param_type" in text for text in flooded_bridge["gcs"]["statustext"])
    rows = read_csv(flooded_bridge["run_dir"] / "setpoints.csv")
    assert not ((rows["accepted"] == 1) & (abs(rows["V_ref"] - TRIM_V - 2.0) < 0.1)).any()
