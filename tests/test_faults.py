"""The fault spec, the seeded fault model, the scheduler, and the decoder's late frames."""

from __future__ import annotations

import threading
import time

import pytest

from bus.catalog import Catalog
from bus.codec import DecodedFrame, FrameDecoder, FrameEncoder, Rejection
from bus.fault_spec import MAX_BURST, FaultSpec, parse_faults
from bus.faults import FaultLog, FaultModel, FaultScheduler
from config.errors import ConfigError

CATALOG = Catalog.from_config()
SPEC = "drop=0.01,burst=5,delay=2ms,jitter=1ms,duplicate=0.005,reorder=0.005,corrupt=0.005"


def test_the_issue_spec_parses_with_units():
    spec = parse_faults(SPEC)
    assert spec == FaultSpec(drop=0.01, burst=5, delay=0.002, jitter=0.001, duplicate=0.005,
                             reorder=0.005, corrupt=0.005)
    assert parse_faults(str(spec)) == spec  # the printed form reads back
    assert parse_faults(None) == FaultSpec() and not FaultSpec().active


def test_a_yaml_file_gives_the_same_spec(tmp_path):
    path = tmp_path / "faults.yaml"
    path.write_text("drop: 0.01\nburst: 5\ndelay: 2ms\njitter: 0.001\nduplicate: 0.005\n"
                    "reorder: 0.005\ncorrupt: 0.005\n")
    assert parse_faults(str(path)) == parse_faults(SPEC)


@pytest.mark.parametrize("text, words", [
    ("drop=2", ["drop=2", "allowed 0 .. 0.5"]),
    ("drop=nan", ["drop=nan", "allowed 0 .. 0.5"]),
    ("burst=40", ["burst=40", f"allowed 1 .. {MAX_BURST}"]),
    ("burst=1.5", ["burst", "whole number"]),
    ("delay=3 parsecs", ["delay", "not a duration"]),
    ("jitter=5s", ["jitter=5s", "allowed 0 .. 1000 ms"]),
    ("explode=1", ["unknown fault 'explode'", "drop, duplicate"]),
    ("drop", ["'drop' is not key=value"]),
    ("drop=0.5,corrupt=0.5,duplicate=0.5", ["> 1"]),
    ("drop=0.01,drop=0.02", ["'drop' given twice", "drop=0.01", "drop=0.02"]),
])
def test_bad_specs_name_the_key_and_the_allowed_range(text, words):
    with pytest.raises(ConfigError) as info:
        parse_faults(text)
    for word in words:
        assert word in str(info.value)


def test_every_bad_key_of_a_spec_is_named_at_once():
    with pytest.raises(ConfigError) as info:
        parse_faults("drop=2,burst=99,explode=1")
    for words in ("drop=2 out of range", "burst=99 out of range", "unknown fault 'explode'"):
        assert words in str(info.value)


def test_a_bad_yaml_file_is_named(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("- drop\n")
    with pytest.raises(ConfigError, match="bad.yaml: expected a mapping"):
        parse_faults(str(path))
    path.write_text("drop: 0.9\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: drop=0.9 out of range"):
        parse_faults(str(path))
    path.write_text("drop: 0.01\ndrop: 0.02\n")
    with pytest.raises(ConfigError, match=r"bad.yaml, line 2: duplicate key 'drop'"):
        parse_faults(str(path))


def _decisions(seed: int, n: int = 5000, stream: str = "plant->flight_computer"):
    model = FaultModel(parse_faults(SPEC), seed, stream)
    return [(d.action, tuple(d.copies)) for d in
            (model.decide(0x120, bytes(range(6))) for _ in range(n))]


def test_the_same_seed_gives_the_same_faults_and_another_seed_others():
    assert _decisions(7) == _decisions(7)
    assert _decisions(7) != _decisions(8)
    assert _decisions(7) != _decisions(7, stream="flight_computer->plant")


def test_fault_rates_bursts_delays_and_bit_flips():
    model = FaultModel(parse_faults(SPEC), 1, "s")
    data = bytes(range(6))
    decisions = [model.decide(0x120, data) for _ in range(100_000)]
    actions = [d.action for d in decisions]
    starts = sum(1 for i, a in enumerate(actions) if a == "drop" and
                 (i == 0 or actions[i - 1] != "drop"))
    assert 0.008 < starts / len(actions) < 0.012
    runs, run = [], 0
    for action in actions + ["pass"]:
        if action == "drop":
            run += 1
        elif run:
            runs.append(run)
            run = 0
    assert max(runs) <= 2 * 5 and min(runs) >= 5  # bursts of 5 (two may touch)
    for kind in ("corrupt", "duplicate", "reorder"):
        assert 0.003 < actions.count(kind) / len(actions) < 0.007
    delays = [c[0] for d in decisions for c in d.copies]
    assert min(delays) >= 0.001 - 1e-12 and max(delays) <= 0.003 + 1e-12
    for d in decisions:
        if d.action == "corrupt":
            flipped = int.from_bytes(d.copies[0][1], "big") ^ int.from_bytes(data, "big")
            assert bin(flipped).count("1") == 1
        elif d.action == "duplicate":
            assert [c[1] for c in d.copies] == [data, data]
    assert [d.index for d in decisions[:3]] == [0, 1, 2]


def _deliveries(spec: str, frames: list[bytes]) -> tuple[list, dict]:
    got: list = []
    log = FaultLog(None)
    done = threading.Event()

    def deliver(_stream, _ident, data):
        got.append(data)
        if len(got) >= len(frames):
            done.set()

    scheduler = FaultScheduler(deliver, log)
    model = FaultModel(parse_faults(spec), 0, "s")
    for data in frames:
        scheduler.submit("s", 0x120, model.decide(0x120, data))
        time.sleep(0.001)
    done.wait(5.0)
    scheduler.close()
    return got, log.snapshot()["s"]["0x120"]


def test_delay_and_jitter_never_reorder_frames_of_one_type():
    frames = [bytes([i]) for i in range(200)]
    got, counts = _deliveries("delay=3ms,jitter=3ms", frames)
    assert got == frames
    assert counts["frames"] == counts["delivered"] == 200 and counts["pending"] == 0


def test_reorder_swaps_a_frame_with_the_next_one():
    frames = [i.to_bytes(2, "big") for i in range(300)]
    got, counts = _deliveries("reorder=0.2", frames)
    assert sorted(got) == frames and got != frames
    for i, (a, b) in enumerate(zip(got, got[1:], strict=False)):
        if a > b:
            assert int.from_bytes(a, "big") - int.from_bytes(b, "big") == 1, i
    assert counts["reordered"] > 0 and counts["delivered"] == 300


def test_decoder_counts_a_reordered_frame_once_as_out_of_order_not_lost():
    encoder, decoder = FrameEncoder(CATALOG), FrameDecoder(CATALOG)
    values = {"airspeed_ft_s": 190.0, "pitch_rad": 0.0, "altitude_ft": 2000.0}
    frames = [encoder.encode("sensors", values) for _ in range(5)]
    order = [0, 2, 1, 3, 4]  # frame 1 arrives after frame 2
    results = [decoder.decode(f.arbitration_id, f.data) for f in (frames[i] for i in order)]
    assert isinstance(results[2], Rejection) and results[2].kind == "out_of_order"
    assert all(isinstance(r, DecodedFrame) for i, r in enumerate(results) if i != 2)
    stats = decoder.stats["sensors"]
    assert (stats["accepted"], stats["lost"], stats["out_of_order"]) == (4, 0, 1)
    # sent 5 = accepted 4 + lost 0 + rejected 1


def test_decoder_counts_a_corrupt_frame_that_overtook_a_reordered_one_once():
    """Frame 1 held back (reorder), frame 2 corrupted: the receiver gets 0, 2 (corrupt), 1, 3.

    Frame 2 is rejected as corrupt; accepting frame 1 (the next counter) must not forget it,
    else frame 3's gap counts frame 2 lost as well (the soak's ``unaccounted = -1``)."""
    encoder, decoder = FrameEncoder(CATALOG), FrameDecoder(CATALOG)
    values = {"airspeed_ft_s": 190.0, "pitch_rad": 0.0, "altitude_ft": 2000.0}
    frames = [encoder.encode("sensors", values) for _ in range(5)]
    flipped = bytearray(frames[2].data)
    flipped[3] ^= 0x10
    arrivals = [frames[0].data, bytes(flipped), frames[1].data, frames[3].data, frames[4].data]
    results = [decoder.decode(frames[0].arbitration_id, data) for data in arrivals]
    assert [getattr(r, "kind", "accepted") for r in results] == [
        "accepted", "corrupt", "accepted", "accepted", "accepted"]
    stats = decoder.stats["sensors"]
    # sent 5 = accepted 4 + lost 0 + rejected 1
    assert (stats["accepted"], stats["lost"], stats["corrupt"]) == (4, 0, 1)


@pytest.mark.parametrize("seed", range(4))
def test_every_frame_through_the_fault_chain_is_accounted_for_once(seed):
    """Seeded faults (many of each, and every combination of neighbours) through the real
    scheduler into the real decoder: sent + duplicates = accepted + lost + rejected."""
    spec = "drop=0.03,burst=2,duplicate=0.1,reorder=0.2,corrupt=0.2"
    encoder, decoder = FrameEncoder(CATALOG), FrameDecoder(CATALOG)
    n = 3000
    frames = [encoder.encode("sensors", {"airspeed_ft_s": 150.0 + i % 100, "pitch_rad": 0.0,
                                         "altitude_ft": 2000.0}) for i in range(n)]
    got: list[bytes] = []
    log = FaultLog(None)
    scheduler = FaultScheduler(lambda _s, _i, data: got.append(data), log)
    model = FaultModel(parse_faults(spec), seed, "s")
    actions = []
    decoder.decode(frames[0].arbitration_id, frames[0].data)  # the receiver is listening
    for frame in frames[1:]:  # no delay: a held frame goes right after the next one
        decision = model.decide(frame.arbitration_id, frame.data)
        actions.append(decision.action)
        scheduler.submit("s", frame.arbitration_id, decision)
    scheduler.close(drain_s=2.0)
    counts = log.snapshot()["s"][f"0x{frames[0].arbitration_id:03X}"]
    assert counts["pending"] == 0 and counts["delivered"] == len(got)
    for data in got:
        decoder.decode(frames[0].arbitration_id, data)
    stats = decoder.stats["sensors"]
    rejected = sum(stats[k] for k in ("corrupt", "duplicated", "replayed", "out_of_order"))
    assert stats["corrupt"] == counts["corrupted"] and stats["replayed"] == 0
    unseen = 0  # frames dropped at the very end: no gap shows them
    while actions[-1 - unseen] == "drop":
        unseen += 1
    assert stats["lost"] == counts["dropped"] - unseen
    assert n - unseen + counts["duplicated"] == stats["accepted"] + stats["lost"] + rejected
