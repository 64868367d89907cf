"""Freshness and run checks of the decoder: replayed, duplicated and foreign frames.

A frame whose alive counter is not newer than the last accepted one (up to
``BEHIND_WINDOW`` counts behind, across the 15 -> 0 wrap) is ``replayed``; an exact repeat of
the last accepted frame (a lockstep re-send) stays ``duplicated``; a frame with another run's
tag is ``foreign``.  None of them is accepted.  On the code before, every one of these was
accepted (counted as lost frames at most).
"""

from __future__ import annotations

import pytest

from bus.catalog import Catalog, run_tag
from bus.codec import (
    STAT_KEYS,
    DecodedFrame,
    FrameDecoder,
    FrameEncoder,
    encode,
)
from bus.freshness import BEHIND_WINDOW, RESYNC_AFTER_S
from config.bus_schema import BusConfig

CATALOG = Catalog.from_config(BusConfig(run_id="alpha"))
VALUES = {"elevator_rad": 0.1, "flap_rad": 0.0, "throttle": 0.3}


def kinds(decoder: FrameDecoder, frames, at: float = 0.0) -> list[str]:
    out = []
    for frame in frames:
        result = decoder.decode(frame.arbitration_id, frame.data, at)
        out.append("ok" if isinstance(result, DecodedFrame) else result.kind)
    return out


@pytest.mark.parametrize("start", [0, 9, 13, 15])  # 13, 15: the window spans the wrap
def test_frames_behind_the_last_accepted_are_replayed_across_the_wrap(start):
    decoder = FrameDecoder(CATALOG)
    sent = [encode(CATALOG, "controls", VALUES, start + i) for i in range(6)]
    assert kinds(decoder, sent) == ["ok"] * 6
    last = start + 5
    replays = [encode(CATALOG, "controls", {**VALUES, "elevator_rad": -0.4}, last - back)
               for back in range(0, BEHIND_WINDOW + 1)]
    assert kinds(decoder, replays) == ["replayed"] * (BEHIND_WINDOW + 1)
    # the sender goes on: its next frames are fresh again
    assert kinds(decoder, [encode(CATALOG, "controls", VALUES, last + 1)]) == ["ok"]
    stats = decoder.stats["controls"]
    assert stats == {**dict.fromkeys(STAT_KEYS, 0), "received": 8 + BEHIND_WINDOW, "accepted": 7,
                     "replayed": BEHIND_WINDOW + 1}
    assert "replayed frame" in decoder.reasons[-1]


def test_an_exact_resend_is_a_duplicate_and_a_gap_beyond_the_window_is_loss():
    decoder = FrameDecoder(CATALOG)
    first = encode(CATALOG, "controls", VALUES, 3)
    jump = encode(CATALOG, "controls", VALUES, 3 + 15 - BEHIND_WINDOW)  # newest still fresh
    assert kinds(decoder, [first, first, jump]) == ["ok", "duplicated", "ok"]
    assert decoder.stats["controls"]["lost"] == 14 - BEHIND_WINDOW
    assert decoder.stats["controls"]["duplicated"] == 1


def test_frames_of_another_run_are_foreign_whatever_their_counter():
    other = Catalog.from_config(BusConfig(run_id="beta"))
    assert run_tag("alpha") != run_tag("beta")
    decoder = FrameDecoder(CATALOG)
    foreign = [FrameEncoder(other).encode(name, values) for name, values in (
        ("controls", VALUES), ("sync", {"kind": 3, "node": 1}))]
    assert kinds(decoder, foreign) == ["foreign", "foreign"]
    assert decoder.stats["controls"]["foreign"] == decoder.stats["sync"]["foreign"] == 1
    assert decoder.stats["controls"]["accepted"] == 0
    assert "another run" in decoder.reasons[-1]
    # and they leave the sequence alone: this run's first frame is accepted
    assert kinds(decoder, [encode(CATALOG, "controls", VALUES, 0)]) == ["ok"]


def test_a_restarted_sender_is_resynchronized_after_its_silence():
    """Its counters start again at 0, within the window behind the old sender's last (2):
    after RESYNC_AFTER_S of silence they start the sequence anew instead of being replays."""
    decoder = FrameDecoder(CATALOG)
    old = [encode(CATALOG, "controls", VALUES, c) for c in range(3)]
    new = [encode(CATALOG, "controls", {**VALUES, "throttle": 0.5}, c) for c in range(3)]
    assert kinds(decoder, old, at=10.0) == ["ok"] * 3
    assert kinds(decoder, new[:1], at=10.0 + RESYNC_AFTER_S / 2) == ["replayed"]  # too soon
    silent = 10.0 + RESYNC_AFTER_S * 1.5
    assert kinds(decoder, [old[-1]], at=silent) == ["duplicated"]  # an exact repeat stays one
    assert kinds(decoder, new, at=silent) == ["ok"] * 3
    stats = decoder.stats["controls"]
    assert stats["accepted"] == 6 and stats["lost"] == 0 and stats["replayed"] == 1
    assert "resynchronized at counter 0" in decoder.reasons[-1]
