"""Bus latency benchmark: rig frames over Zenoh and the CAN hub against raw Zenoh ping-pong.

Prints one JSON object.  Every echo peer runs in its own process; one-way latencies compare
the sender's and the echo's :func:`time.monotonic` (one clock per machine).  Figures are in
microseconds.  Run: ``python -m bench.bench_bus`` (or ``rig bench --only bus``).
"""

from __future__ import annotations

import argparse
import json
import queue
import statistics
import subprocess
import sys
import time

from bus.can_hub import CanHub, free_port
from bus.catalog import Catalog
from bus.codec import FrameDecoder, FrameEncoder
from bus.testing import REPO, EchoPeer, can_config, warm_up, zenoh_config
from bus.transport import now, open_transport
from bus.zenoh_transport import session_config

ROUND_TRIPS = 1000
BURST = 1000
RAW_PAYLOAD = 64


def summary(samples_s: list[float]) -> dict:
    """p50/p99/max/mean of a list of durations in seconds, in microseconds."""
    ordered = sorted(samples_s)
    pick = lambda q: ordered[min(len(ordered) - 1, int(q * len(ordered)))]  # noqa: E731
    return {"n": len(ordered), "p50_us": round(pick(0.5) * 1e6, 1),
            "p99_us": round(pick(0.99) * 1e6, 1), "max_us": round(ordered[-1] * 1e6, 1),
            "mean_us": round(statistics.fmean(ordered) * 1e6, 1)}


def bench_rig(config, label: str) -> dict:
    """Round trip (encode, send, echo decodes and re-encodes, receive, decode) and one way."""
    catalog = Catalog.from_config(config)
    encoder, decoder = FrameEncoder(catalog), FrameDecoder(catalog)
    values = {"airspeed_ft_s": 190.66, "pitch_rad": 0.01, "altitude_ft": 2000.0}
    with EchoPeer(config, "flight_computer", mode="reencode") as peer, open_transport(
        config, "plant"
    ) as transport:
        warm_up(transport)
        sent, round_trips, lost = [], [], 0
        for _ in range(ROUND_TRIPS):
            t0 = now()
            transport.send(encoder.encode("sensors", values))
            frame = transport.recv(1.0)
            if frame is None:
                lost += 1
                sent.append(t0)
                continue
            decoder.decode(frame.arbitration_id, frame.data, frame.timestamp)
            round_trips.append(now() - t0)
            sent.append(t0)
        burst_start = now()
        for _ in range(BURST):
            transport.send(encoder.encode("sensors", values))
        received = 0
        while received < BURST and transport.recv(2.0) is not None:
            received += 1
        report = peer.finish(transport)
    times = report["recv_times"]
    one_way = [r - s for s, r in zip(sent, times[:ROUND_TRIPS], strict=False)]
    burst_times = times[ROUND_TRIPS:]
    rate = (len(burst_times) - 1) / (burst_times[-1] - burst_start) if len(burst_times) > 1 else 0
    return {"transport": label, "round_trip": summary(round_trips), "one_way": summary(one_way),
            "frames_per_s": round(rate), "lost": lost, "echo_stats": report["stats"]["sensors"]}


def raw_echo(endpoint: str) -> int:
    """Bare zenoh echo: subscribe ``bench/ping``, put each payload on ``bench/pong``."""
    import zenoh

    config = zenoh_config().zenoh.model_copy(update={"connect": [endpoint]})
    session = zenoh.open(session_config(config, "flight_computer"))
    publisher = session.declare_publisher("bench/pong", express=True)
    done = queue.SimpleQueue()

    def on_sample(sample):
        payload = sample.payload.to_bytes()
        if payload == b"quit":
            done.put(True)
        else:
            publisher.put(payload)

    subscriber = session.declare_subscriber("bench/ping", on_sample)
    try:
        done.get(timeout=60)
    except queue.Empty:
        pass
    subscriber.undeclare()
    publisher.undeclare()
    session.close()
    return 0


def bench_raw_zenoh() -> dict:
    """Bare zenoh ping-pong with the rig's session settings (64-byte payload)."""
    import zenoh

    config = zenoh_config()
    session = zenoh.open(session_config(config.zenoh, "plant"))
    pongs: queue.SimpleQueue = queue.SimpleQueue()
    subscriber = session.declare_subscriber("bench/pong", lambda s: pongs.put(now()))
    publisher = session.declare_publisher("bench/ping", express=True)
    peer = subprocess.Popen([sys.executable, "-m", "bench.bench_bus", "--raw-echo",
                             config.zenoh.listen[0]], cwd=REPO)
    payload = bytes(RAW_PAYLOAD)
    try:
        deadline = now() + 20
        while now() < deadline:  # warm up until the echo answers
            publisher.put(payload)
            try:
                pongs.get(timeout=0.1)
                break
            except queue.Empty:
                continue
        time.sleep(0.2)
        while not pongs.empty():
            pongs.get()
        round_trips, lost = [], 0
        for _ in range(ROUND_TRIPS):
            t0 = now()
            publisher.put(payload)
            try:
                round_trips.append(pongs.get(timeout=1.0) - t0)
            except queue.Empty:
                lost += 1
        publisher.put(b"quit")
        peer.wait(timeout=20)
    finally:
        if peer.poll() is None:
            peer.kill()
            peer.wait(timeout=10)
        subscriber.undeclare()
        publisher.undeclare()
        session.close()
    return {"transport": "raw_zenoh", "payload_bytes": RAW_PAYLOAD,
            "round_trip": summary(round_trips), "lost": lost}


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and print one JSON object on stdout."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--raw-echo", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.raw_echo:
        return raw_echo(args.raw_echo)
    started = time.monotonic()
    raw = bench_raw_zenoh()
    rig_zenoh = bench_rig(zenoh_config(), "zenoh")
    with CanHub(port=free_port()) as hub:
        rig_can = bench_rig(can_config(hub.port), "can_hub")
    ratio = rig_zenoh["round_trip"]["p50_us"] / raw["round_trip"]["p50_us"]
    result = {
        "benchmark": "bus",
        "round_trips": ROUND_TRIPS,
        "raw_zenoh": raw,
        "rig_zenoh": rig_zenoh,
        "rig_can_hub": rig_can,
        "rig_roundtrip_over_raw_zenoh": round(ratio, 3),
        "rig_roundtrip_over_raw_zenoh_goal": 1.3,
        "elapsed_s": round(time.monotonic() - started, 2),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
