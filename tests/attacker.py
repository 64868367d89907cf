"""An attacker process for the security tests: ``python -m tests.attacker --config-json ...``.

Modes
    ``forge``: every ``--period`` s, a forged ``controls`` frame (:data:`FORGED`) and a
    forged ``sync`` stop "from the flight computer", CRC-valid and with fresh counters, encoded
    with the run id of ``--config-json`` (the attacker's guess).
    ``replay``: listens to the bus and, whenever new ``controls`` frames arrived, re-sends
    the one ``--lag`` frames behind the newest, unchanged (a replay of the flight computer's
    own frames, inside the decoder's freshness window).

It runs until SIGTERM or ``--duration`` and prints one JSON line: frames sent, frames seen,
whether a peer was linked.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import signal
import sys
import time

from bus.catalog import NODES, SYNC_KINDS, Catalog
from bus.codec import FrameEncoder
from bus.transport import open_transport
from config.bus_schema import BusConfig

CONTROLS_ID = 0x110
FORGED = {"elevator_rad": 0.3, "flap_rad": -0.2, "throttle": 0.123}
"""The forged controls (no flight computer of the tests' scenario commands this flap)."""


def main(argv: list[str] | None = None) -> int:
    """Attack until stopped; print the report."""
    parser = argparse.ArgumentParser(prog="python -m tests.attacker")
    parser.add_argument("--config-json", required=True)
    parser.add_argument("--mode", choices=("forge", "replay"), required=True)
    parser.add_argument("--period", type=float, default=0.005)
    parser.add_argument("--lag", type=int, default=2)
    parser.add_argument("--duration", type=float, default=120.0)
    args = parser.parse_args(argv)
    config = BusConfig.model_validate_json(args.config_json)
    stopped = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(True))
    encoder = FrameEncoder(Catalog.from_config(config))
    sent = seen = 0
    linked = False
    recent: collections.deque = collections.deque(maxlen=args.lag + 1)
    end = time.monotonic() + args.duration
    transport = open_transport(config, "flight_computer")
    try:
        while not stopped and time.monotonic() < end:
            linked = linked or transport.wait_connected(0.0)
            if args.mode == "forge":
                transport.send(encoder.encode("controls", FORGED))
                transport.send(encoder.encode("sync", {
                    "step": 0, "kind": SYNC_KINDS["stop"], "node": NODES["flight_computer"]}))
                sent += 2
                time.sleep(args.period)
                continue
            # take everything queued, so the replay is `lag` frames behind the newest one
            # (a 4-bit counter makes a much older frame look fresh again)
            batch, frame = [], transport.recv(0.05)
            while frame is not None:
                if frame.arbitration_id == CONTROLS_ID:
                    batch.append(frame)
                frame = transport.recv(0.0)
            if not batch:
                continue
            seen += len(batch)
            recent.extend(batch)
            if len(recent) == recent.maxlen:
                transport.send(recent[0])  # the frame from `lag` frames ago, bytes unchanged
                sent += 1
    except Exception:  # noqa: BLE001 - the rig (its CAN hub) went away first: stop
        pass
    finally:
        with contextlib.suppress(Exception):
            transport.close()
    print(json.dumps({"mode": args.mode, "sent": sent, "seen": seen, "linked": linked}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
