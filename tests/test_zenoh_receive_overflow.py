"""A node that cannot keep up with a flood keeps the newest frames and is never held up.

The Zenoh subscriber's channel is bounded (``bus.zenoh_transport.CHANNEL_CAPACITY``).  A
flood faster than the node drains it used to fill a FIFO channel: zenoh's receive thread
then blocked on it, and the node's own sends waited behind it (the plant's loop stood still
for seconds, and ``rig up`` killed it).  A ring channel drops the oldest frames instead.
Real sessions in two processes.
"""

from __future__ import annotations

import subprocess

from bus.backends import open_transport
from bus.zenoh_transport import CHANNEL_CAPACITY
from tests.bus_loopback import python_command, zenoh_config
from tests.rig_cli import REPO

EXTRA = 3000
"""Frames sent beyond the channel's capacity."""

FLOODER = """
import sys, time
from bus.backends import open_transport
from bus.transport import ReceivedFrame
from config.bus_schema import BusConfig
config = BusConfig.model_validate_json(sys.argv[1])
transport = open_transport(config, "flight_computer")
assert transport.wait_connected(30.0), "no link to the receiver"
time.sleep(0.5)
total = int(sys.argv[2])
for index in range(total):
    transport.send(ReceivedFrame(0x110, index.to_bytes(4, "big"), 0.0))
transport.close()
print("sent", total)
"""


def test_a_flood_beyond_the_channel_keeps_the_newest_frames():
    config = zenoh_config()
    total = CHANNEL_CAPACITY + EXTRA
    receiver = open_transport(config, "plant")
    try:
        flooder = subprocess.run(python_command(FLOODER, config.model_dump_json(), str(total)),
                                 cwd=REPO, capture_output=True, text=True, timeout=300)
        assert flooder.returncode == 0, flooder.stderr[-2000:]
        indices = []
        frame = receiver.recv(5.0)  # nothing was taken while the flood came in
        while frame is not None:
            indices.append(int.from_bytes(frame.data, "big"))
            frame = receiver.recv(0.5)
    finally:
        receiver.close()
    assert indices, "no frame received"
    assert len(indices) <= CHANNEL_CAPACITY
    assert indices == sorted(indices)  # in order, each at most once
    assert indices[-1] == total - 1, f"the newest frame was lost (last {indices[-1]})"
    assert indices[0] > 0  # the oldest went
