"""The message catalog: every frame, every signal, its bits and its full-scale range.

The catalog is the rig's single source of truth for what crosses the bus.  Its analog
signals *are* the A/D and D/A converters.  The catalog builds a :class:`cantools.database.Database`
from that definition, so cantools' scale, offset and length perform the quantization and any
CAN tool reads the traffic through the exported DBC.

Converter convention (as a real offset-binary ADC): the range ``[minimum, maximum)`` of a
signal of ``n`` bits is cut into ``2**n`` codes, ``LSB = (maximum - minimum) / 2**n``; code
``i`` reads ``minimum + i * LSB``, so the top code is ``maximum - LSB`` and zero is exact for
a symmetric range (zero elevator deviation stays zero).  Values beyond the codes saturate at
the end codes and are flagged.

Frame layout (classic CAN, 11-bit identifiers, little-endian signals)::

    byte 0        CRC-8 (SAE J1850) over the identifier (2 bytes, big-endian) and bytes 1..n-1
    bits 8..11    alive counter (4 bits, wraps 15 -> 0)
    bits 12..15   run tag (4 bits of a hash of the run id, :func:`run_tag`)
    bits 16..     the frame's payload signals, packed in catalog order

The run tag is a frame field rather than a CAN hub channel because a CAN bus (and a
python-can-remote hub) is one shared medium: only a field in every frame lets a receiver tell
a frame of its own run from one of another run (or from an old recording) on the same bus, and
the same bytes then carry it over Zenoh too (where the key expression also names the run).

Conventions: sensors are absolute physical values; elevator and flap are deviations from
trim (rad); throttle is absolute (0..1).

The module is longer than most: about a fifth of it is the frame table (``_FRAMES``), data
kept beside the :class:`Catalog` that resolves it, so that a frame's definition and its
resolution read in one place.  The bit layout and the fast codec are
:mod:`bus.frame_layout` and :mod:`bus.compiled_frame`.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cantools
from cantools.database.conversion import LinearConversion

from bus.errors import BusError
from bus.frame_layout import FrameLayout
from config.bus_schema import BusConfig, SignalRange

COUNTER_BITS = 4
"""Width of every frame's alive counter."""
COUNTER_CYCLE = 1 << COUNTER_BITS
"""Frames after which an alive counter repeats (it counts modulo this)."""
CRC_BITS = 8
"""Width of every frame's CRC-8."""
RUN_TAG_BITS = 4
"""Width of every frame's run tag (:func:`run_tag`)."""
RUN_TAG_START = CRC_BITS + COUNTER_BITS
"""First bit of the run tag."""
HEADER_BITS = CRC_BITS + COUNTER_BITS + RUN_TAG_BITS
"""Bits used by the CRC, the counter and the run tag at the start of every frame."""
MAX_DATA_BYTES = 8
"""Classic CAN payload limit."""

NODES = {"plant": 0, "flight_computer": 1, "monitor": 2}
"""Node numbers carried by ``sync``, ``heartbeat`` and ``status`` frames."""
SYNC_KINDS = {"start": 0, "reply": 2, "stop": 3}
"""Meaning of the ``sync`` frame's ``kind`` signal (the kinds that are sent)."""
NODE_STATES = {"init": 0, "running": 1}
"""Meaning of the ``heartbeat`` frame's ``state`` signal (the states that are sent)."""
CLOCK_KINDS = {"request": 0, "receive": 1, "transmit": 2, "receive_high": 3}
"""Meaning of the ``clock`` frame's ``kind`` signal: the request (``t1``) and the three pieces
of its answer (``t2``, ``t3``, the high word of ``t2``; :mod:`bus.runtime.clock_offset`)."""
CLOCK_SEQ_BITS = 12
"""Width of the ``clock`` frame's exchange number (it wraps)."""


def run_tag(run_id: str) -> int:
    """The 4-bit run tag every frame of run ``run_id`` carries (BLAKE2b of the id, mod 16).

    Four bits is what classic CAN leaves at 16-bit converters (the ``controls`` frame then
    fills all 64 bits).  Two random run ids share a tag with probability 1/16, so ``rig up``
    picks run ids whose tag differs from every other run active on the host
    (:func:`bus.ports.new_run_id`); over Zenoh the key expression carries the whole run id
    as well.
    """
    return hashlib.blake2b(run_id.encode(), digest_size=1).digest()[0] % (1 << RUN_TAG_BITS)


@dataclass(frozen=True)
class _Field:
    """A payload signal in the static frame definition (range/bits resolved later)."""

    name: str
    unit: str = ""
    bits: int | None = None  # None: analog, bits and range from the config
    comment: str = ""


_NODE = _Field("node", bits=2, comment="sender: 0 plant, 1 flight_computer, 2 monitor")

# name -> (arbitration id, payload fields, comment).  Lower id = higher bus priority.
_FRAMES: dict[str, tuple[int, tuple[_Field, ...], str]] = {
    "sync": (
        0x100,
        (
            _Field("kind", bits=2, comment="0 start, 2 reply, 3 stop"),
            _NODE,
        ),
        "Lockstep start and stop (a step's request and reply are the controls and sensors "
        "frames themselves, matched by their alive counters).",
    ),
    "controls": (
        0x110,
        (
            _Field("elevator_rad", "rad", comment="elevator deviation from trim"),
            _Field("flap_rad", "rad", comment="flap deviation from trim"),
            _Field("throttle", "1", comment="throttle, absolute 0..1"),
        ),
        "D/A: the flight computer's commands.",
    ),
    "sensors": (
        0x120,
        (
            _Field("airspeed_ft_s", "ft/s", comment="airspeed V"),
            _Field("pitch_rad", "rad", comment="pitch angle theta"),
            _Field("altitude_ft", "ft", comment="altitude H"),
        ),
        "A/D: measured outputs y = [V, theta, H].",
    ),
    "sensors_aux": (
        0x121,
        (
            _Field("alpha_rad", "rad", comment="angle of attack alpha"),
            _Field("pitch_rate_rad_s", "rad/s", comment="pitch rate q"),
        ),
        "A/D: the remaining states for full-state runs.",
    ),
    "setpoint": (
        0x130,
        (
            _Field("airspeed_ft_s", "ft/s", comment="commanded airspeed Vref"),
            _Field("pitch_rad", "rad", comment="commanded pitch angle theta_ref"),
        ),
        "Set points from the ground station (the telemetry bridge), checked by it and by the "
        "flight computer against telemetry.envelope.",
    ),
    "truth": (
        0x140,
        (
            _Field("alpha_rad", "rad", comment="true angle of attack alpha"),
            _Field("pitch_rate_rad_s", "rad/s", comment="true pitch rate q"),
        ),
        "The plant's truth of the states the sensors frame lacks, at telemetry.bus_rate_hz "
        "(real time), for the ground station.",
    ),
    "fc_state": (
        0x150,
        (
            _Field("airspeed_ft_s", "ft/s", comment="V_ref in force"),
            _Field("pitch_rad", "rad", comment="theta_ref in force"),
            _Field("sensor_age_ms", "ms", bits=8, comment="age of the newest sensor frame "
                                                         "at the sample (saturates)"),
        ),
        "The flight computer's set point in force and sensor age, at telemetry.bus_rate_hz.",
    ),
    "fc_estimate": (
        0x151,
        (
            _Field("alpha_rad", "rad", comment="observer estimate alpha_hat"),
            _Field("pitch_rate_rad_s", "rad/s", comment="observer estimate q_hat"),
        ),
        "The observer's estimates, at telemetry.bus_rate_hz.",
    ),
    "clock": (
        0x160,
        (
            _NODE,
            _Field("kind", bits=2, comment="0 request (t1), 1 receive (t2), 2 transmit (t3), "
                                           "3 receive_high (the bits of t2 above the low word)"),
            _Field("seq", bits=CLOCK_SEQ_BITS, comment="exchange number (wraps)"),
            _Field("stamp_us", "us", bits=32, comment="low 32 bits of the stamp's "
                                                      "CLOCK_MONOTONIC microseconds"),
        ),
        "Clock offset exchange (NTP's four timestamps): the flight computer's request and the "
        "plant's answer in three pieces, every bus.clock_sync.period_s in real time.",
    ),
    "heartbeat": (
        0x700,
        (
            _NODE,
            _Field("state", bits=4, comment="0 init, 1 running, 2 stopped, 3 fault"),
            _Field("uptime_s", "s", bits=16, comment="seconds since start (saturates)"),
        ),
        "Liveness of a node.",
    ),
    "status": (
        0x710,
        (
            _NODE,
            _Field("saturated", bits=1, comment="a converter saturated since the last status"),
            _Field("frames_lost", bits=12, comment="frames lost so far (saturates)"),
            _Field("frames_corrupt", bits=12, comment="frames rejected so far (saturates)"),
            _Field("overruns", bits=16, comment="deadline overruns so far (saturates)"),
        ),
        "Health counters of a node (plant and flight computer, at telemetry.bus_rate_hz).",
    ),
}


@dataclass(frozen=True)
class SignalSpec:
    """One payload signal.

    Attributes
    ----------
    name : str
        Signal name, unit in the name (``airspeed_ft_s``).
    start, bits : int
        Start bit (little-endian numbering) and length.
    minimum, maximum : float
        Full scale: physical value of count 0 and of the top count ``2**bits - 1``
        (for an analog channel ``maximum`` is the configured maximum minus one LSB).
    scale, offset : float
        ``physical = raw * scale + offset``; ``scale`` is the LSB.
    analog : bool
        A converter channel (range from the config) rather than an integer field.
    unit, comment : str
    """

    name: str
    start: int
    bits: int
    minimum: float
    maximum: float
    scale: float
    offset: float
    analog: bool
    unit: str
    comment: str

    @property
    def lsb(self) -> float:
        """Physical value of one count (the converter's resolution)."""
        return self.scale

    @property
    def raw_max(self) -> int:
        """Largest raw count."""
        return (1 << self.bits) - 1


@dataclass(frozen=True)
class FrameSpec:
    """One frame: identifier, length in bytes and payload signals."""

    name: str
    frame_id: int
    length: int
    signals: tuple[SignalSpec, ...]
    comment: str

    @property
    def signal_names(self) -> tuple[str, ...]:
        """Payload signal names in layout order."""
        return tuple(s.name for s in self.signals)


def _signal(field: _Field, start: int, config: BusConfig) -> SignalSpec:
    if field.bits is not None:
        top = float((1 << field.bits) - 1)
        return SignalSpec(
            field.name, start, field.bits, 0.0, top, 1.0, 0.0, False, field.unit, field.comment
        )
    span: SignalRange = getattr(config.ranges, field.name)
    bits = span.bits if span.bits is not None else config.converter_bits
    scale = (span.maximum - span.minimum) / (1 << bits)
    return SignalSpec(
        field.name,
        start,
        bits,
        float(span.minimum),
        span.minimum + ((1 << bits) - 1) * scale,
        scale,
        float(span.minimum),
        True,
        field.unit,
        field.comment,
    )


class Catalog:
    """Every frame of the rig, resolved against a :class:`BusConfig`.

    Parameters
    ----------
    frames : mapping of str to FrameSpec
        Frames by name.
    run_tag : int
        The run tag this catalog's encoders stamp and its decoders accept (:func:`run_tag`).

    Notes
    -----
    Build it with :meth:`from_config`.  :attr:`database` is the equivalent cantools database;
    :meth:`quantize` is the in-process harness's A/D and D/A converter, bit-identical to an
    encode/decode round trip through :mod:`bus.codec`.
    """

    def __init__(self, frames: Mapping[str, FrameSpec], run_tag: int = 0) -> None:
        if not 0 <= run_tag < 1 << RUN_TAG_BITS:
            raise BusError(f"run tag {run_tag} outside 0 .. {(1 << RUN_TAG_BITS) - 1}")
        self.run_tag = run_tag
        self.frames: dict[str, FrameSpec] = dict(frames)
        self.by_id: dict[int, FrameSpec] = {f.frame_id: f for f in self.frames.values()}
        self.database = self._build_database()
        self._messages = {f: self.database.get_message_by_name(f) for f in self.frames}
        # name -> FrameLayout read off the cantools message (None: use cantools' own codec)
        self._layouts = {
            f: FrameLayout(m) if FrameLayout.supports(m) else None
            for f, m in self._messages.items()
        }
        # name -> tuple of (signal name, minimum, maximum, scale, offset) for quantize()
        self._converters = {
            f.name: tuple((s.name, s.minimum, s.maximum, s.scale, s.offset) for s in f.signals)
            for f in self.frames.values()
        }

    @classmethod
    def from_config(cls, bus_config: BusConfig | None = None) -> Catalog:
        """Resolve the frame definition against the converter bits and ranges of a config
        (and its run id: :attr:`run_tag`).

        Raises
        ------
        BusError
            A frame would exceed 8 data bytes (only possible with wider custom ranges).
        """
        config = bus_config if bus_config is not None else BusConfig()
        frames = {}
        for name, (frame_id, fields, comment) in _FRAMES.items():
            start = HEADER_BITS
            signals = []
            for field in fields:
                spec = _signal(field, start, config)
                signals.append(spec)
                start += spec.bits
            length = math.ceil(start / 8)
            if length > MAX_DATA_BYTES:
                raise BusError(
                    f"frame {name!r} needs {start} bits ({length} bytes) > {MAX_DATA_BYTES} bytes"
                    " of classic CAN; lower bus.converter_bits or a range's bits"
                )
            frames[name] = FrameSpec(name, frame_id, length, tuple(signals), comment)
        return cls(frames, run_tag(config.run_id))

    # -- look-ups ---------------------------------------------------------------------------
    def frame(self, name: str) -> FrameSpec:
        """The frame called ``name``; :class:`BusError` naming the known frames otherwise."""
        try:
            return self.frames[name]
        except KeyError:
            raise BusError(f"unknown frame {name!r}; known: {sorted(self.frames)}") from None

    def signal(self, frame_name: str, signal_name: str) -> SignalSpec:
        """One payload signal of a frame."""
        for spec in self.frame(frame_name).signals:
            if spec.name == signal_name:
                return spec
        raise BusError(
            f"frame {frame_name!r} has no signal {signal_name!r}; "
            f"it has {list(self.frame(frame_name).signal_names)}"
        )

    def message(self, frame_name: str) -> cantools.database.can.Message:
        """The cantools message of a frame."""
        self.frame(frame_name)
        return self._messages[frame_name]

    def layout(self, frame_name: str) -> FrameLayout | None:
        """The fast bit layout of a frame, or ``None`` if only cantools can pack it."""
        self.frame(frame_name)
        return self._layouts[frame_name]

    def lsb(self, frame_name: str, signal_name: str) -> float:
        """Resolution (one count) of a signal, in its unit."""
        return self.signal(frame_name, signal_name).lsb

    # -- quantization -----------------------------------------------------------------------
    def quantize(
        self, frame_name: str, values: Mapping[str, float]
    ) -> tuple[dict[str, float], frozenset[str]]:
        """Pass values through the frame's converters, exactly as encode -> decode would.

        Parameters
        ----------
        frame_name : str
            A frame of the catalog.
        values : mapping of str to float
            One physical value per payload signal of the frame (extra keys are ignored).

        Returns
        -------
        quantized : dict of str to float
            The decoded physical values (same arithmetic as cantools: ``round`` half to even
            of ``(value - offset) / scale``, then ``raw * scale + offset``).
        saturated : frozenset of str
            Signals whose value lay beyond full scale (they are clipped, never wrapped).

        Raises
        ------
        BusError
            A signal is missing or not finite.
        """
        clipped, saturated = self.clip(frame_name, values)
        converters = self._converters[frame_name]
        return {
            name: round((clipped[name] - offset) / scale) * scale + offset
            for name, _lo, _hi, scale, offset in converters
        }, saturated

    def clip(
        self, frame_name: str, values: Mapping[str, float]
    ) -> tuple[dict[str, float], frozenset[str]]:
        """Clip values to the frame's full scale (no rounding); same errors as :meth:`quantize`."""
        try:
            converters = self._converters[frame_name]
        except KeyError:
            self.frame(frame_name)
            raise
        out: dict[str, float] = {}
        saturated = []
        for name, lo, hi, _scale, _offset in converters:
            try:
                value = values[name]
            except KeyError:
                raise BusError(f"frame {frame_name!r}: missing signal {name!r}") from None
            if not value <= hi:
                if value != value:
                    raise BusError(f"frame {frame_name!r}: signal {name!r} is NaN")
                value = hi
                saturated.append(name)
            elif value < lo:
                value = lo
                saturated.append(name)
            out[name] = value
        return out, frozenset(saturated)

    # -- export -----------------------------------------------------------------------------
    def _build_database(self) -> cantools.database.Database:
        from cantools.database.can import Message, Node, Signal

        messages = []
        for frame in self.frames.values():
            signals = [
                Signal("crc", 0, CRC_BITS, comment="CRC-8 SAE J1850 over id and bytes 1..n-1"),
                Signal("counter", CRC_BITS, COUNTER_BITS, comment="alive counter"),
                Signal("run", RUN_TAG_START, RUN_TAG_BITS,
                       comment="run tag: BLAKE2b(run id) mod 16"),
            ]
            for spec in frame.signals:
                signals.append(
                    Signal(
                        spec.name,
                        spec.start,
                        spec.bits,
                        is_signed=False,
                        conversion=(
                            LinearConversion(spec.scale, spec.offset, is_float=False)
                            if spec.analog
                            else None
                        ),
                        minimum=spec.minimum,
                        maximum=spec.maximum,
                        unit=spec.unit or None,
                        comment=spec.comment or None,
                    )
                )
            messages.append(
                Message(
                    frame.frame_id, frame.name, frame.length, signals, comment=frame.comment
                )
            )
        nodes = [Node(name) for name in NODES]
        return cantools.database.Database(messages=messages, nodes=nodes)

    def dbc_string(self) -> str:
        """The catalog as DBC text (readable by ``cantools.database.load_file``)."""
        return self.database.as_dbc_string()


def sensor_frames(measurement: str) -> tuple[str, ...]:
    """Sensor frames a run needs: ``sensors``, plus ``sensors_aux`` for ``full_state``."""
    return ("sensors", "sensors_aux") if measurement == "full_state" else ("sensors",)


def merge_frames(frames: Sequence[str],
                 values: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """One sample's sensor signals: the values of each of ``frames`` (by frame name), merged
    in their order (the flight computer's merge in every path: offline, lockstep, real
    time)."""
    merged: dict[str, float] = {}
    for frame in frames:
        merged.update(values[frame])
    return merged
