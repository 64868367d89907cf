"""Echo peer: a separate process that sends every frame it receives straight back.

Used by the cross-process tests and the benchmark, and handy to check a link by hand::

    python -m tests.echo_peer --config-json "$(python -c 'from config.bus_schema import BusConfig;
        print(BusConfig().model_dump_json())')" --role flight_computer

Modes: ``raw`` returns the bytes untouched (after counting the frame in the decoder's
stats); ``reencode`` decodes the frame and answers with the same values freshly encoded, as a
rig node would; ``bytes`` returns the bytes without decoding them (no codec: the benchmark's
transport-only round trip).
A frame with id :data:`QUIT_ID` ends the peer, which then prints one JSON object on
stdout: the decoder's ``stats``, ``echoed`` count and the monotonic ``recv_times``.
Frames with id :data:`PING_ID` are echoed but not timed (link warm-up).
"""

from __future__ import annotations

import argparse
import json
import sys

from bus.backends import open_transport
from bus.catalog import Catalog
from bus.codec import DecodedFrame, FrameDecoder, FrameEncoder
from bus.runtime.arguments import seconds
from bus.transport import Transport
from config.bus_schema import BusConfig

PING_ID = 0x7FF
"""Warm-up frame id (not in the catalog)."""
QUIT_ID = 0x7FE
"""Frame id that makes the echo peer report and exit (not in the catalog)."""


def run_echo(transport: Transport, catalog: Catalog, mode: str, idle_timeout: float) -> dict:
    """Echo frames until :data:`QUIT_ID` or ``idle_timeout`` seconds of silence.

    Returns
    -------
    dict
        ``stats`` (per frame type), ``echoed`` (int), ``recv_times`` (monotonic s, list).
    """
    decoder = FrameDecoder(catalog)
    encoder = FrameEncoder(catalog)
    recv_times: list[float] = []
    echoed = 0
    while True:
        frame = transport.recv(idle_timeout)
        if frame is None or frame.arbitration_id == QUIT_ID:
            break
        if frame.arbitration_id != PING_ID:
            recv_times.append(frame.timestamp)
        if mode == "bytes":
            transport.send(frame)
            echoed += 1
            continue
        decoded = decoder.decode(frame.arbitration_id, frame.data, frame.timestamp)
        if mode == "reencode" and isinstance(decoded, DecodedFrame):
            transport.send(encoder.encode(decoded.name, decoded.values))
        else:
            transport.send(frame)
        echoed += 1
    return {"stats": decoder.stats, "echoed": echoed, "recv_times": recv_times,
            "reasons": list(decoder.reasons)}


def main(argv: list[str] | None = None) -> int:
    """Command line of the echo peer (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m tests.echo_peer", description=__doc__)
    parser.add_argument("--config-json", default="{}", help="the BusConfig as JSON")
    parser.add_argument("--role", default="flight_computer", choices=["plant", "flight_computer",
                                                                     "monitor"])
    parser.add_argument("--mode", default="raw", choices=["raw", "reencode", "bytes"])
    parser.add_argument("--idle-timeout", type=seconds, default=30.0)
    args = parser.parse_args(argv)
    config = BusConfig.model_validate_json(args.config_json)
    catalog = Catalog.from_config(config)
    with open_transport(config, args.role) as transport:
        result = run_echo(transport, catalog, args.mode, args.idle_timeout)
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
