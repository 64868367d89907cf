"""Hostile frames: arbitrary ids, lengths and bytes into the node-facing decode path.

Every frame ends as a :class:`DecodedFrame` with finite values or a counted
:class:`Rejection`; nothing raises, and the decoded sensors never drive the law to a
non-finite command.  ``bench/fuzz_codec.py`` runs the same property under atheris for 10^6
inputs.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus.catalog import Catalog
from bus.codec import STAT_KEYS, FrameDecoder, FrameEncoder, frame_crc
from flight_computer.law import ControlLaw
from flight_computer.lqr_design import design_controller
from tests.decoder_property import check_decode

CATALOG = Catalog.from_config()
FRAMES = list(CATALOG.frames.values())
IDS = st.one_of(
    st.sampled_from([f.frame_id for f in FRAMES]),
    st.integers(0, 0x7FF),
    st.integers(-(2**40), 2**40),
)
RAW = st.binary(max_size=72)


@st.composite
def valid_crc_frames(draw):
    """A known frame of the right length with a matching CRC: only the payload is hostile."""
    spec = draw(st.sampled_from(FRAMES))
    body = draw(st.binary(min_size=spec.length - 1, max_size=spec.length - 1))
    return spec.frame_id, bytes((frame_crc(spec.frame_id, b"\0" + body),)) + body


FRAME = st.one_of(st.tuples(IDS, RAW), valid_crc_frames(),
                  st.tuples(IDS, RAW.map(bytearray)), st.tuples(IDS, RAW.map(memoryview)))


@pytest.fixture(scope="module")
def law(cfg):
    return ControlLaw(design_controller(cfg), cfg.controller.law)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frames=st.lists(FRAME, min_size=1, max_size=30))
def test_any_frames_decode_or_count_as_rejected(frames):
    decoder = FrameDecoder(CATALOG)
    for arbitration_id, data in frames:
        before = {name: dict(c) for name, c in decoder.stats.items()}
        result = check_decode(decoder, arbitration_id, data)  # raises on any violation
        changed = {
            (name, key): decoder.stats[name][key] - before[name][key]
            for name in decoder.stats for key in STAT_KEYS
            if decoder.stats[name][key] != before[name][key]
        }
        name = result.name
        assert changed.pop((name, "received")) == 1
        charged = "accepted" if result.accepted else result.kind
        assert changed.pop((name, charged)) == 1
        # besides: only a loss tally (gap in the counter) or the saturation flag
        assert set(changed) <= {(name, "lost"), (name, "saturated")}


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(frames=st.lists(st.one_of(valid_crc_frames(), st.tuples(IDS, RAW)), max_size=40))
def test_decoded_sensors_never_drive_the_law_to_a_non_finite_command(law, frames):
    law.reset()
    decoder = FrameDecoder(CATALOG)
    for arbitration_id, data in frames:
        result = check_decode(decoder, arbitration_id, data, law=law)
        if result.command is not None:
            assert not result.command.held  # decoded values are finite: never held


def test_genuine_frames_still_decode():
    encoder, decoder = FrameEncoder(CATALOG), FrameDecoder(CATALOG)
    values = {"airspeed_ft_s": 205.0, "pitch_rad": 0.05, "altitude_ft": 2000.0}
    for _ in range(20):
        frame = encoder.encode("sensors", values)
        result = check_decode(decoder, frame.arbitration_id, frame.data)
        assert result.accepted
        assert math.isclose(result.values["airspeed_ft_s"], 205.0, abs_tol=0.1)
    assert decoder.stats["sensors"]["accepted"] == 20
