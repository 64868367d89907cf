"""Catalog, quantization, codec and DBC export (in process)."""

from __future__ import annotations

import subprocess
import sys

import cantools
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from bus.catalog import Catalog
from bus.codec import STAT_KEYS, DecodedFrame, FrameDecoder, FrameEncoder, Rejection, encode
from bus.errors import BusError
from bus.recording import BusRecorder, read_log
from config.bus_schema import BusConfig
from tests.rig_cli import REPO, run_rig

CATALOG = Catalog.from_config()
ANALOG_FRAMES = ["sensors", "sensors_aux", "controls", "setpoint"]


def mid_values(catalog: Catalog, frame: str) -> dict[str, float]:
    return {s.name: (s.minimum + s.maximum) / 2 for s in catalog.frame(frame).signals}


def test_default_config_is_valid_and_matches_yaml():
    with open(REPO / "config" / "bus.yaml") as handle:
        section = yaml.safe_load(handle)["bus"]
    assert BusConfig.model_validate(section) == BusConfig()


def test_bad_config_is_refused_with_the_field_name():
    with pytest.raises(ValidationError, match="converter_bits"):
        BusConfig(converter_bits=17)
    with pytest.raises(ValidationError, match="maximum"):
        BusConfig.model_validate({"ranges": {"throttle": {"minimum": 1.0, "maximum": 0.0}}})
    with pytest.raises(ValidationError, match="bogus"):
        BusConfig.model_validate({"bogus": 1})


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_frames_fit_classic_can_at_every_sweep_resolution(bits):
    catalog = Catalog.from_config(BusConfig(converter_bits=bits))
    ids = [f.frame_id for f in catalog.frames.values()]
    assert len(set(ids)) == len(ids) and all(i < 0x800 for i in ids)
    for frame in catalog.frames.values():
        assert frame.length <= 8
        for signal in frame.signals:
            if signal.analog:
                assert signal.bits == bits
    assert set(catalog.frames) >= {"sensors", "sensors_aux", "controls", "setpoint", "sync",
                                   "heartbeat", "status"}


def test_altitude_is_the_coarsest_sensor_channel():
    lsb = {s.name: s.lsb for s in CATALOG.frame("sensors").signals}
    assert lsb["altitude_ft"] == pytest.approx(10000 / 4096)
    assert lsb["altitude_ft"] > 10 * max(v for k, v in lsb.items() if k != "altitude_ft")


def test_per_signal_bits_override():
    config = BusConfig.model_validate(
        {"converter_bits": 10, "ranges": {"altitude_ft": {"minimum": 0, "maximum": 8192,
                                                          "bits": 16}}}
    )
    catalog = Catalog.from_config(config)
    assert catalog.signal("sensors", "altitude_ft").bits == 16
    assert catalog.lsb("sensors", "altitude_ft") == 0.125
    assert catalog.signal("sensors", "airspeed_ft_s").bits == 10


def test_a_value_encodes_to_its_exact_counts():
    signal = CATALOG.signal("sensors", "altitude_ft")
    values = {"airspeed_ft_s": 100.0, "pitch_rad": -0.6, "altitude_ft": 7 * signal.lsb}
    frame = encode(CATALOG, "sensors", values, counter=5)
    raw = CATALOG.message("sensors").decode(frame.data, scaling=False)
    assert raw == {"crc": frame.data[0], "counter": 5, "run": CATALOG.run_tag,
                   "airspeed_ft_s": 0, "pitch_rad": 0,
                   "altitude_ft": 7}
    zero = CATALOG.quantize("controls", {"elevator_rad": 0.0, "flap_rad": 0.0, "throttle": 0.5})
    assert zero == ({"elevator_rad": 0.0, "flap_rad": 0.0, "throttle": 0.5}, frozenset())


def test_saturation_is_flagged_and_never_wraps():
    values = {"airspeed_ft_s": 1e6, "pitch_rad": -5.0, "altitude_ft": 2000.0}
    quantized, saturated = CATALOG.quantize("sensors", values)
    assert saturated == {"airspeed_ft_s", "pitch_rad"}
    assert quantized["airspeed_ft_s"] == CATALOG.signal("sensors", "airspeed_ft_s").maximum
    assert quantized["pitch_rad"] == -0.6
    frame = encode(CATALOG, "sensors", values)
    assert frame.saturated == saturated
    decoded = FrameDecoder(CATALOG).decode(frame.arbitration_id, frame.data)
    assert decoded.values == quantized and decoded.saturated >= saturated


def test_missing_or_nan_signal_is_an_error_naming_it():
    with pytest.raises(BusError, match="altitude_ft"):
        CATALOG.quantize("sensors", {"airspeed_ft_s": 190.0, "pitch_rad": 0.0})
    with pytest.raises(BusError, match="pitch_rad"):
        encode(CATALOG, "sensors", {"airspeed_ft_s": 190.0, "pitch_rad": float("nan"),
                                    "altitude_ft": 0.0})
    with pytest.raises(BusError, match="unknown frame"):
        CATALOG.quantize("nope", {})


finite = st.floats(min_value=-1e5, max_value=1e5, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(bits=st.sampled_from([8, 10, 12, 16]), frame=st.sampled_from(ANALOG_FRAMES),
       data=st.data())
def test_quantize_is_bit_identical_to_encode_decode(bits, frame, data):
    catalog = Catalog.from_config(BusConfig(converter_bits=bits))
    values = {name: data.draw(finite) for name in catalog.frame(frame).signal_names}
    quantized, saturated = catalog.quantize(frame, values)
    encoded = encode(catalog, frame, values)
    decoded = FrameDecoder(catalog).decode(encoded.arbitration_id, encoded.data)
    assert isinstance(decoded, DecodedFrame)
    assert decoded.values == quantized  # exact float equality
    assert encoded.saturated == saturated
    # cantools' own scaled decode agrees too
    scaled = catalog.message(frame).decode(encoded.data, scaling=True)
    assert {k: scaled[k] for k in quantized} == quantized


@settings(max_examples=300, deadline=None)
@given(bits=st.sampled_from([8, 10, 12, 16]), frame=st.sampled_from(ANALOG_FRAMES),
       data=st.data())
def test_quantization_error_is_at_most_half_an_lsb(bits, frame, data):
    catalog = Catalog.from_config(BusConfig(converter_bits=bits))
    values = {}
    for signal in catalog.frame(frame).signals:
        values[signal.name] = data.draw(
            st.floats(min_value=signal.minimum, max_value=signal.maximum)
        )
    quantized, saturated = catalog.quantize(frame, values)
    assert not saturated
    for signal in catalog.frame(frame).signals:
        error = abs(quantized[signal.name] - values[signal.name])
        assert error <= signal.lsb / 2 * (1 + 1e-9)


@settings(max_examples=500, deadline=None)
@given(arbitration_id=st.integers(min_value=0, max_value=0x7FF),
       data=st.binary(max_size=64))
def test_decoder_never_crashes_on_arbitrary_bytes(arbitration_id, data):
    decoder = FrameDecoder(CATALOG)
    result = decoder.decode(arbitration_id, data, 1.0)
    assert isinstance(result, DecodedFrame | Rejection)
    assert decoder.total("received") == 1


def test_each_rejection_is_counted_once_per_frame_type_with_a_reason():
    encoder, decoder = FrameEncoder(CATALOG), FrameDecoder(CATALOG)
    values = mid_values(CATALOG, "sensors")
    frames = [encoder.encode("sensors", values) for _ in range(6)]
    results = [decoder.decode(frames[0].arbitration_id, frames[0].data)]
    results.append(decoder.decode(frames[0].arbitration_id, frames[0].data))  # duplicate
    bad = bytearray(frames[1].data)
    bad[3] ^= 0x10
    results.append(decoder.decode(0x120, bytes(bad)))  # corrupt
    results.append(decoder.decode(0x120, frames[1].data[:-1]))  # wrong length
    results.append(decoder.decode(0x123, frames[1].data))  # unknown id
    results.append(decoder.decode(0x120, frames[1].data))
    results.append(decoder.decode(0x120, frames[3].data))  # frame 2 lost
    kinds = [r.kind if isinstance(r, Rejection) else "ok" for r in results]
    assert kinds == ["ok", "duplicated", "corrupt", "wrong_length", "unknown", "ok", "ok"]
    stats = decoder.stats["sensors"]
    assert stats == {**dict.fromkeys(STAT_KEYS, 0), "received": 6, "accepted": 3, "lost": 1,
                     "duplicated": 1, "corrupt": 1, "wrong_length": 1}
    assert decoder.stats["unknown"]["unknown"] == 1
    reasons = "\n".join(decoder.reasons)
    for word in ("repeated", "CRC", "bytes, expected", "unknown arbitration id 0x123", "lost"):
        assert word in reasons
    assert decoder.stats["controls"]["received"] == 0


def test_counters_are_tracked_per_sender_node():
    encoders = [FrameEncoder(CATALOG), FrameEncoder(CATALOG)]
    decoder = FrameDecoder(CATALOG)
    for _ in range(3):
        for node, encoder in enumerate(encoders):
            frame = encoder.encode("heartbeat", {"node": node, "state": 1, "uptime_s": 5})
            assert isinstance(decoder.decode(frame.arbitration_id, frame.data), DecodedFrame)
    assert decoder.stats["heartbeat"]["duplicated"] == 0


def _rig(*args: str) -> subprocess.CompletedProcess:
    return run_rig(*args, check=False, timeout=60)


def test_rig_bus_dbc_loads_in_cantools_and_a_recording_decodes(tmp_path):
    dbc = tmp_path / "hilrig.dbc"
    result = _rig("bus", "dbc", "--output", str(dbc))
    assert result.returncode == 0, result.stderr
    assert str(dbc) in result.stdout
    database = cantools.database.load_file(str(dbc))
    assert {m.name for m in database.messages} == set(CATALOG.frames)
    assert database.get_message_by_name("sensors").frame_id == 0x120

    log = tmp_path / "run.log"
    encoder = FrameEncoder(CATALOG)
    sensors = {"airspeed_ft_s": 190.0, "pitch_rad": 0.05, "altitude_ft": 2500.0}  # a code
    with BusRecorder(log) as recorder:
        for t, (name, values) in enumerate(
            [("sensors", sensors), ("controls", mid_values(CATALOG, "controls"))]
        ):
            frame = encoder.encode(name, values)
            recorder.write(frame.arbitration_id, frame.data, 100.0 + t, is_rx=False)
    messages = read_log(log)
    assert [m.arbitration_id for m in messages] == [0x120, 0x110]
    with open(log) as stdin:
        decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(dbc)],
                                 stdin=stdin, capture_output=True, text=True, timeout=60)
    assert decoded.returncode == 0, decoded.stderr
    assert "sensors(" in decoded.stdout and "controls(" in decoded.stdout
    assert "altitude_ft: 2500.0 ft" in decoded.stdout


def test_rig_bus_dbc_to_stdout():
    result = _rig("bus", "dbc")
    assert result.returncode == 0, result.stderr
    assert cantools.database.load_string(result.stdout, "dbc").get_message_by_name("controls")


def test_asc_recording_is_read_back(tmp_path):
    path = tmp_path / "run.asc"
    frame = encode(CATALOG, "setpoint", {"airspeed_ft_s": 175.0, "pitch_rad": 0.05})
    with BusRecorder(path) as recorder:
        recorder.write(frame.arbitration_id, frame.data, 1.0, is_rx=True)
    (message,) = read_log(path)
    assert (message.arbitration_id, bytes(message.data)) == (frame.arbitration_id, frame.data)


def test_recorder_flushes_while_running(tmp_path):
    path = tmp_path / "live.log"
    recorder = BusRecorder(path, flush_period=0.05)
    try:
        recorder.write(0x120, b"\x01\x02", 1.0, is_rx=True)
        recorder.flush()
        assert "120#0102" in path.read_text()
    finally:
        recorder.close()
    with pytest.raises(BusError, match="suffix"):
        BusRecorder(tmp_path / "x.txt")
