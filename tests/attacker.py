"""An attacker process for the security tests: ``python -m tests.attacker --config-json ...``.

Modes
    ``forge``: every ``--period`` s, a forged ``controls`` frame (:data:`FORGED`) and a
    forged ``sync`` stop "from the flight computer", CRC-valid and with fresh counters, encoded
    with the run id of ``--config-json`` (the attacker's guess).
    ``replay``: listens to the bus and, whenever new ``controls`` frames arrived, re-sends
    the one ``--lag`` frames behind the newest, unchanged (a replay of the flight computer's
    own frames, inside the decoder's freshness window).

    ``flood``: takes the run tag of the first frame it sees (and the counter of the flight
    computer's ``controls`` if it sees them), then sends well-formed ``controls``
    (:data:`FORGED`) with the tag copied and the counter continued, ``--rate`` frames/s (0: as
    fast as it can).
    ``noise``: random bytes of random length (0 to 8) under the ``controls`` id; on Zenoh also
    payloads of 0 and 1 byte, too short to carry an id.
    ``random-ids``: random bytes under random 11-bit arbitration ids.

It runs until SIGTERM or ``--duration`` and prints one JSON line: frames sent, frames seen,
whether a peer was linked.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import itertools
import json
import random
import signal
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

from bus.backends import open_transport
from bus.catalog import NODES, SYNC_KINDS, Catalog, run_tag
from bus.codec import FrameEncoder
from config.bus_schema import BusConfig

CONTROLS_ID = 0x110
FORGED = {"elevator_rad": 0.3, "flap_rad": -0.2, "throttle": 0.123}
"""The forged controls (no flight computer of the tests' scenario commands this flap)."""


def _copied_tag(transport, stopped: list, end: float):
    """The run tag of the first frame seen and the counter of a ``controls`` frame among the
    first second's (0 if none came: a Zenoh peer may see only the plant's frames)."""
    tag = counter = None
    until = end
    while not stopped and time.monotonic() < until and counter is None:
        frame = transport.recv(0.05)
        if frame is None or len(frame.data) < 2:
            continue
        if tag is None:
            tag, until = frame.data[1] >> 4, min(end, time.monotonic() + 1.0)
        if frame.arbitration_id == CONTROLS_ID:
            counter = frame.data[1] & 0x0F
    return None if tag is None else (tag, counter or 0)


def flood_controls(transport, config: BusConfig, stopped: list, end: float):
    """``flood`` mode (module docstring): the frames to send."""
    seen = _copied_tag(transport, stopped, end)
    if seen is None:
        return
    tag, counter = seen
    twin = next(f"twin{i}" for i in range(1000) if run_tag(f"twin{i}") == tag)
    encoder = FrameEncoder(Catalog.from_config(config.model_copy(update={"run_id": twin})))
    for index in itertools.count():
        yield encoder.encode("controls", FORGED, counter=counter + 1 + index)


def flood_noise(transport, config: BusConfig, stopped: list, end: float):
    """``noise`` mode (module docstring): the frames to send (``None`` id: a bare payload)."""
    rng = random.Random(1)
    zenoh = hasattr(transport, "_publisher")
    for index in itertools.count():
        if zenoh and index % 10 == 0:
            yield RawFrame(None, rng.randbytes(index % 20 // 10))
        else:
            yield RawFrame(CONTROLS_ID, rng.randbytes(rng.randrange(9)))


def flood_ids(transport, config: BusConfig, stopped: list, end: float):
    """``random-ids`` mode (module docstring): the frames to send."""
    rng = random.Random(2)
    while True:
        yield RawFrame(rng.randrange(0x800), rng.randbytes(8))


@dataclass(frozen=True)
class RawFrame:
    """A frame as the transports send it: any id, any bytes."""

    arbitration_id: int | None
    data: bytes


FLOODS = {"flood": flood_controls, "noise": flood_noise, "random-ids": flood_ids}
"""Flood modes -> the generator of their frames."""


def send_flood(transport, frames, rate: float, stopped: list, end: float) -> Iterator[int]:
    """Send ``frames`` at ``rate`` per second (0: unpaced) until stopped or ``end``; yields
    after each frame sent (a bare payload goes straight to the Zenoh publisher)."""
    start = time.monotonic()
    for index, frame in enumerate(frames):
        if stopped or time.monotonic() >= end:
            return
        if frame.arbitration_id is None:
            transport._publisher(CONTROLS_ID).put(frame.data)
        else:
            transport.send(frame)
        yield index
        if rate > 0 and (ahead := start + (index + 1) / rate - time.monotonic()) > 1e-3:
            time.sleep(ahead)  # in steps of 1 ms or more: a sleep per frame overshoots


def main(argv: list[str] | None = None) -> int:
    """Attack until stopped; print the report."""
    parser = argparse.ArgumentParser(prog="python -m tests.attacker")
    parser.add_argument("--config-json", required=True)
    parser.add_argument("--mode", choices=("forge", "replay", *FLOODS), required=True)
    parser.add_argument("--rate", type=float, default=0.0)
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
            if args.mode in FLOODS:
                frames = FLOODS[args.mode](transport, config, stopped, end)
                for _ in send_flood(transport, frames, args.rate, stopped, end):
                    sent += 1
                linked = linked or transport.wait_connected(0.0)
                break
            if args.mode == "forge":
                transport.send(encoder.encode("controls", FORGED))
                transport.send(encoder.encode("sync", {
                    "kind": SYNC_KINDS["stop"], "node": NODES["flight_computer"]}))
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
