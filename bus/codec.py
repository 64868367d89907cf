"""Codec: physical values <-> counts <-> frame bytes, on cantools, with counter and CRC-8.

:class:`FrameEncoder` clips every signal to full scale (flagging saturation, never wrapping),
lets cantools turn the physical values into counts and bytes, stamps the alive counter, the
run tag and the CRC-8.  :class:`FrameDecoder` checks identifier, length, CRC, run tag and the
counter's freshness before cantools decodes the counts; every rejection is counted per frame
type with a readable reason, and arbitrary bytes never raise.

The freshness of the alive counter (duplicated, replayed, out-of-order and lost frames, and the
resynchronization after a silent sender) is :mod:`bus.freshness`'s state machine, which
:meth:`FrameDecoder.decode` asks once a frame's bytes have passed.
"""

from __future__ import annotations

import collections
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

try:  # the Rust implementation; crccheck (a cantools dependency) is the fallback
    from fastcrc.crc8 import sae_j1850 as _crc8
except ImportError:  # pragma: no cover - depends on the environment
    from crccheck.crc import Crc8SaeJ1850

    _crc8 = Crc8SaeJ1850.calc

from bus.catalog import (
    COUNTER_CYCLE,
    CRC_BITS,
    RUN_TAG_BITS,
    RUN_TAG_START,
    Catalog,
    FrameLayout,
    FrameSpec,
)
from bus.errors import BusError
from bus.fastnew import EMPTY, fast_constructor
from bus.freshness import RESYNC_AFTER_S, Freshness

UNKNOWN = "unknown"
"""Key of :attr:`FrameDecoder.stats` under which frames with unknown identifiers are counted."""
STAT_KEYS = (
    "received",
    "accepted",
    "lost",
    "duplicated",
    "corrupt",
    "wrong_length",
    "unknown",
    "saturated",
    "foreign",
    "replayed",
    "out_of_order",
)
"""Counters kept per frame type by :class:`FrameDecoder`."""


def frame_crc(arbitration_id: int, data: bytes) -> int:
    """CRC-8 (SAE J1850) of a frame: over the identifier (2 bytes big-endian) and ``data[1:]``."""
    return _crc8(arbitration_id.to_bytes(2, "big") + bytes(data[1:]))


@dataclass(frozen=True, slots=True)
class EncodedFrame:
    """A frame ready for any transport.

    Attributes
    ----------
    arbitration_id : int
        11-bit CAN identifier.
    data : bytes
        Payload, byte 0 the CRC-8.
    name : str
        Catalog frame name.
    counter : int
        Alive counter stamped into the frame.
    saturated : frozenset of str
        Signals clipped at full scale.
    """

    arbitration_id: int
    data: bytes
    name: str = ""
    counter: int = 0
    saturated: frozenset[str] = frozenset()


@dataclass(frozen=True, slots=True)
class DecodedFrame:
    """A frame that passed every check.

    Attributes
    ----------
    name : str
    values : dict of str to float
        Physical payload values (counter and CRC removed).
    counter : int
    saturated : frozenset of str
        Signals at the end of their full scale (count 0 or the top count); the sender may
        have clipped them.
    timestamp : float
        Reception time (monotonic seconds) as given to :meth:`FrameDecoder.decode`.
    """

    name: str
    values: dict[str, float]
    counter: int
    saturated: frozenset[str]
    timestamp: float


@dataclass(frozen=True, slots=True)
class Rejection:
    """A frame that failed a check.

    Attributes
    ----------
    name : str
        Frame name, or ``"unknown"``.
    kind : str
        The counter it was charged to: ``unknown``, ``wrong_length``, ``corrupt``,
        ``foreign`` (another run's tag), ``duplicated`` or ``replayed``.
    reason : str
        Human-readable explanation.
    timestamp : float
    """

    name: str
    kind: str
    reason: str
    timestamp: float


_encoded = fast_constructor(EncodedFrame)
_decoded = fast_constructor(DecodedFrame)
_rejection = fast_constructor(Rejection)

_CRC_TABLE = tuple(_crc8(bytes((i ^ 0xFF,))) ^ 0xFF for i in range(256))
"""The CRC-8's register update of one byte (``register = table[register ^ byte]``), read off
:func:`frame_crc`'s own implementation: a register starts at 0xFF and ends XORed with 0xFF."""

_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Catalog -> frame name -> :class:`CompiledFrame` (or ``None``)."""


def _crc_lines(spec: FrameSpec) -> list[str]:
    """Generated lines that leave in ``crc`` the CRC-8 of the frame held in ``word`` (its
    bytes 1..n-1, little-endian), the identifier's bytes folded into the first update."""
    start = _crc8(spec.frame_id.to_bytes(2, "big")) ^ 0xFF  # the register after the id
    lines = []
    for index in range(1, spec.length):
        byte = f"(word >> {8 * index})" + (" & 255" if index < spec.length - 1 else "")
        register = start if index == 1 else "crc"
        lines.append(f"    crc = _table[{register} ^ {byte}]")
    lines.append("    crc ^= 255")
    return lines


class CompiledFrame:
    """Straight-line encode and decode of one frame, generated from the catalog and cantools.

    The catalog's run tag is a constant of the generated encode.

    The code is generated once per frame (as :func:`collections.namedtuple` does; the text is
    in :attr:`source`) from the frame's :class:`~bus.catalog.FrameSpec` (full-scale clip
    bounds, LSB and offset of the decoded values, exactly what :meth:`Catalog.clip` and
    :class:`FrameDecoder` use) and its :class:`~bus.catalog.FrameLayout` (start bit, length
    and raw-count expression of every signal, read off the cantools message).  It fuses
    clip, pack, CRC and the frame object (encode) and CRC, unpack, scaling and the saturation
    test (check) into one function each, with every constant inlined and the CRC-8 unrolled
    over the frame's bytes (:data:`_CRC_TABLE`): no call beyond the interpreter's own on the
    path of a frame.  ``tests/test_bus_fastcodec.py`` proves the results bit-identical to the
    generic path (``Catalog.clip`` and cantools ``Message.encode``/``Message.decode``).

    Attributes
    ----------
    encode : callable
        ``encode(values, counter) -> EncodedFrame | None``; ``None`` (or an exception) for
        anything the generic path must handle, errors included.
    decode : callable
        ``decode(data) -> (values, saturated list, node)`` for ``data`` of the frame's length
        whose CRC is already checked; ``node`` is the ``node`` signal's count, or 0.
    check : callable
        ``check(data) -> (values, saturated list, node, header) | None`` for ``data`` of the
        frame's length: ``None`` if its CRC fails, else :attr:`decode`'s results and byte 1
        (alive counter in bits 0..3, run tag in bits 4..7).
    source : str
    """

    __slots__ = ("check", "decode", "encode", "source")

    def __init__(self, spec: FrameSpec, layout: FrameLayout, run_tag: int = 0) -> None:
        fields = {name: (shift, mask) for name, shift, mask in layout.fields}
        header_ok = (
            fields.get("crc") == (0, (1 << CRC_BITS) - 1)
            and fields.get("counter") == (CRC_BITS, COUNTER_CYCLE - 1)
            and fields.get("run") == (RUN_TAG_START, (1 << RUN_TAG_BITS) - 1)
            and len(fields) == len(spec.signals) + 3
            and all(s.name in fields for s in spec.signals)
        )
        if not header_ok:
            raise BusError(f"frame {spec.name!r}: layout not supported by CompiledFrame")
        shift, mask = fields["counter"]
        enc = [
            "def encode(values, counter):",
            "    saturated = []",
            "    value = counter",  # crc is 0 until computed: nothing to pack for it
            "    if not isinstance(value, _number):",
            "        return None",
            f"    raw = {layout.raw_code['counter']}",
            f"    if raw.__class__ is not _int or raw < 0 or raw > {mask}:",
            "        return None",
            f"    word = (raw << {shift}) | {run_tag << RUN_TAG_START}",
        ]
        unpack = []
        names = []
        for index, signal in enumerate(spec.signals):
            name = repr(signal.name)
            shift, mask = fields[signal.name]
            enc += [
                f"    value = values[{name}]",
                f"    if not value <= {signal.maximum!r}:",
                "        if value != value:",
                "            return None",
                f"        value = {signal.maximum!r}",
                f"        saturated.append({name})",
                f"    elif value < {signal.minimum!r}:",
                f"        value = {signal.minimum!r}",
                f"        saturated.append({name})",
                "    if not isinstance(value, _number):",
                "        return None",
                f"    raw = {layout.raw_code[signal.name]}",
                f"    if raw.__class__ is not _int or raw < 0 or raw > {mask}:",
                "        return None",
                f"    word |= raw << {shift}",
            ]
            unpack.append(f"    count = (word >> {shift}) & {mask}")
            if signal.analog:
                unpack += [
                    f"    v{index} = count * {signal.scale!r} + {signal.offset!r}",
                    f"    if count == 0 or count == {signal.raw_max}:",
                    f"        saturated.append({name})",
                ]
            else:
                unpack.append(f"    v{index} = count")
            names.append(f"{name}: v{index}")
        enc += [
            *_crc_lines(spec),
            f"    return _make({spec.frame_id}, (word | crc).to_bytes({spec.length}, 'little'), "
            f"{spec.name!r}, counter, _frozenset(saturated) if saturated else _empty)",
        ]
        if "node" in fields:
            shift, mask = fields["node"]
            unpack.append(f"    node = (word >> {shift}) & {mask}")
        else:
            unpack.append("    node = 0")
        values = f"{{{', '.join(names)}}}"
        dec = ["def decode(data):", "    word = _from_bytes(data, 'little')", "    saturated = []",
               *unpack, f"    return {values}, saturated, node"]
        check = ["def check(data):", "    word = _from_bytes(data, 'little')",
                 *_crc_lines(spec), "    if crc != word & 255:", "        return None",
                 "    saturated = []", *unpack,
                 f"    return {values}, saturated, node, (word >> 8) & 255"]
        self.source = "\n".join(enc + [""] + dec + [""] + check) + "\n"
        namespace = {**layout.namespace, "_table": _CRC_TABLE, "_make": _encoded,
                     "_frozenset": frozenset, "_empty": EMPTY}
        exec(compile(self.source, f"<CompiledFrame {spec.name}>", "exec"), namespace)  # noqa: S102
        self.encode = namespace["encode"]
        self.decode = namespace["decode"]
        self.check = namespace["check"]


def compiled_frame(catalog: Catalog, frame_name: str) -> CompiledFrame | None:
    """The :class:`CompiledFrame` of a frame (cached on the catalog), or ``None`` if its
    layout needs the generic path."""
    cache = _COMPILED.setdefault(catalog, {})
    try:
        return cache[frame_name]
    except KeyError:
        pass
    spec = catalog.frame(frame_name)
    layout = catalog.layout(frame_name)
    try:
        compiled = (CompiledFrame(spec, layout, catalog.run_tag) if layout is not None
                    else None)
    except BusError:
        compiled = None
    cache[frame_name] = compiled
    return compiled


def encode(
    catalog: Catalog, frame_name: str, values: Mapping[str, float], counter: int = 0
) -> EncodedFrame:
    """Encode one frame (stateless form of :meth:`FrameEncoder.encode`).

    Parameters
    ----------
    catalog : Catalog
    frame_name : str
    values : mapping of str to float
        Physical value of every payload signal of the frame (extra keys ignored).
    counter : int
        Alive counter, taken modulo 16.

    Raises
    ------
    BusError
        Unknown frame, missing or NaN signal.
    """
    compiled = compiled_frame(catalog, frame_name)
    if compiled is not None:
        counter %= COUNTER_CYCLE
        try:
            result = compiled.encode(values, counter)
        except Exception:  # noqa: BLE001 - the generic path below raises the proper error
            result = None
        if result is not None:
            return result
    return _encode_generic(catalog, frame_name, values, counter)


def _encode_generic(
    catalog: Catalog, frame_name: str, values: Mapping[str, float], counter: int
) -> EncodedFrame:
    """:func:`encode` through :meth:`Catalog.clip` and the layout or cantools."""
    spec = catalog.frame(frame_name)
    clipped, saturated = catalog.clip(frame_name, values)
    counter %= COUNTER_CYCLE
    clipped["crc"] = 0
    clipped["counter"] = counter
    clipped["run"] = catalog.run_tag
    layout = catalog.layout(frame_name)
    word = layout.pack(clipped) if layout is not None else None
    if word is not None:
        # bytes 1..n-1 from the precomputed layout; byte 0 (the CRC field) is still 0 here
        body = (word >> CRC_BITS).to_bytes(spec.length - 1, "little")
        crc = _crc8(spec.frame_id.to_bytes(2, "big") + body)
        return EncodedFrame(spec.frame_id, bytes((crc,)) + body, frame_name, counter, saturated)
    try:
        # Values are clipped to full scale above, so cantools' own range check is redundant.
        raw = catalog.message(frame_name).encode(clipped, scaling=True, padding=False, strict=False)
    except Exception as exc:  # cantools raises several types; keep one hierarchy
        raise BusError(f"frame {frame_name!r}: cannot encode {dict(values)}: {exc}") from exc
    data = bytearray(raw)
    data[0] = frame_crc(spec.frame_id, data)
    return EncodedFrame(spec.frame_id, bytes(data), frame_name, counter, saturated)


class FrameEncoder:
    """Encoder of one sender: keeps an alive counter per frame type.

    Parameters
    ----------
    catalog : Catalog
    """

    def __init__(self, catalog: Catalog) -> None:
        self.catalog = catalog
        self._counters: dict[str, int] = collections.defaultdict(int)
        self._compiled: dict[str, Callable | None] = {}  # name -> CompiledFrame.encode

    def encode(
        self, frame_name: str, values: Mapping[str, float], counter: int | None = None
    ) -> EncodedFrame:
        """Encode a frame with the next alive counter of its type (or ``counter`` if given)."""
        if counter is None:
            counter = self._counters[frame_name]
        self._counters[frame_name] = (counter + 1) % COUNTER_CYCLE
        try:
            fast = self._compiled[frame_name]
        except KeyError:
            compiled = compiled_frame(self.catalog, frame_name)  # BusError: unknown frame
            fast = self._compiled[frame_name] = None if compiled is None else compiled.encode
        if fast is not None:
            try:
                result = fast(values, counter % COUNTER_CYCLE)
            except Exception:  # noqa: BLE001 - encode() below raises the proper error
                result = None
            if result is not None:
                return result
        return encode(self.catalog, frame_name, values, counter)


@dataclass
class FrameDecoder:
    """Decoder of one receiver: validates frames and counts every anomaly per frame type.

    Parameters
    ----------
    catalog : Catalog
    history : int
        How many readable rejection reasons to keep in :attr:`reasons`.
    resync_after_s : float
        Silence of a frame type after which its sequence starts anew
        (:data:`RESYNC_AFTER_S`; timestamps are those given to :meth:`decode`).

    Attributes
    ----------
    stats : dict of str to dict of str to int
        Per frame name (plus ``"unknown"``): the counters of :data:`STAT_KEYS`.
        ``lost`` counts frames missing from the counter sequence (a gap of n counts n-1
        lost, less the frames of that type rejected as corrupt or of wrong length and not
        yet matched to an earlier gap nor damaged copies of a frame accepted beside them, so
        each fault is counted once; such a frame fills a gap that opens within
        :data:`~bus.freshness.BEHIND_WINDOW` frames, as it may have overtaken a late one; the
        frame after the gap is accepted).  An exact repeat of the last accepted frame is
        rejected as ``duplicated``; a counter up to :data:`~bus.freshness.BEHIND_WINDOW`
        behind the last accepted one as ``out_of_order`` if it is one counted as lost (a late
        frame: the loss is taken back), else as ``replayed``, like a repeated counter with
        other bytes (:mod:`bus.freshness`); a CRC mismatch as ``corrupt``; a frame with
        another run's tag as ``foreign``.
    reasons : collections.deque of str
        The most recent rejection and loss reasons.
    """

    catalog: Catalog
    history: int = 100
    resync_after_s: float = RESYNC_AFTER_S
    stats: dict[str, dict[str, int]] = field(init=False)
    reasons: collections.deque = field(init=False)

    def __post_init__(self) -> None:
        names = [*self.catalog.frames, UNKNOWN]
        self.stats = {name: dict.fromkeys(STAT_KEYS, 0) for name in names}
        self.reasons = collections.deque(maxlen=self.history)
        self._freshness = Freshness(self.catalog.frames, self.reasons, self.resync_after_s)
        self._fresh = self._freshness.check  # bound once: decode() calls it for every frame
        self.run_tag = self.catalog.run_tag
        # per arbitration id, everything decode() needs, looked up once: the frame, its
        # counters, its fast layout (None: cantools decodes), the frame id's CRC prefix,
        # (name, analog, scale, offset, top count) of every payload signal, and its
        # CompiledFrame's check (None: the generic path)
        self._entries = {
            f.frame_id: (
                f,
                self.stats[f.name],
                self.catalog.layout(f.name),
                f.frame_id.to_bytes(2, "big"),
                tuple((s.name, s.analog, s.scale, s.offset, s.raw_max) for s in f.signals),
                getattr(compiled_frame(self.catalog, f.name), "check", None),
            )
            for f in self.catalog.frames.values()
        }

    def _reject(self, name: str, kind: str, reason: str, timestamp: float,
                data: bytes = b"") -> Rejection:
        self.stats[name][kind] += 1
        if kind in ("corrupt", "wrong_length"):
            self._freshness.damaged(name, data)
        self.reasons.append(reason)
        return _rejection(name, kind, reason, timestamp)

    def decode(
        self, arbitration_id: int, data: bytes, timestamp: float = 0.0
    ) -> DecodedFrame | Rejection:
        """Check and decode one received frame.

        Parameters
        ----------
        arbitration_id : int
        data : bytes
        timestamp : float
            Reception time (monotonic seconds), copied into the result.

        Returns
        -------
        DecodedFrame or Rejection
            Never raises for any identifier or bytes.
        """
        entry = self._entries.get(arbitration_id)
        if entry is None:
            self.stats[UNKNOWN]["received"] += 1
            return self._reject(
                UNKNOWN, "unknown", f"unknown arbitration id 0x{arbitration_id:X}", timestamp
            )
        spec, counters, layout, id_bytes, payload, check = entry
        name = spec.name
        counters["received"] += 1
        if data.__class__ is not bytes:
            data = bytes(data)
        if len(data) != spec.length:
            return self._reject(
                name,
                "wrong_length",
                f"frame {name!r} (0x{arbitration_id:X}): {len(data)} bytes, expected {spec.length}",
                timestamp,
                data,
            )
        checked = check(data) if check is not None else None
        if checked is None:  # the generic path: it also names the failed check
            crc = _crc8(id_bytes + data[1:])
            if crc != data[0]:
                return self._reject(
                    name,
                    "corrupt",
                    f"frame {name!r} (0x{arbitration_id:X}): CRC 0x{data[0]:02X}, "
                    f"computed 0x{crc:02X}",
                    timestamp,
                    data,
                )
            header = data[1]
        else:
            values, saturated, node, header = checked
        tag = header >> 4  # bits 12..15
        if tag != self.run_tag:
            return self._reject(
                name,
                "foreign",
                f"frame {name!r} (0x{arbitration_id:X}): run tag {tag}, this run's is "
                f"{self.run_tag} (a frame of another run)",
                timestamp,
            )
        counter = header & (COUNTER_CYCLE - 1)
        if checked is None:
            values, saturated, node = self._decode_generic(name, data, layout, payload)
        stale = self._fresh(name, node, counter, data, timestamp, counters)
        if stale is not None:
            return self._reject(name, *stale, timestamp)
        counters["accepted"] += 1
        if saturated:
            counters["saturated"] += 1
        return _decoded(name, values, counter, frozenset(saturated) if saturated else EMPTY,
                        timestamp)

    def _decode_generic(self, name: str, data: bytes, layout, payload) -> tuple:
        """Values, saturated signals and node of a checked frame, via layout or cantools."""
        if layout is not None:
            raw = layout.unpack(data)
        else:
            raw = self.catalog.message(name).decode(data, decode_choices=False, scaling=False)
        values = {}
        saturated = []
        for signal, analog, scale, offset, raw_max in payload:
            count = raw[signal]
            if analog:
                values[signal] = count * scale + offset
                if count == 0 or count == raw_max:
                    saturated.append(signal)
            else:
                values[signal] = count
        return values, saturated, int(raw.get("node", 0))

    def total(self, key: str) -> int:
        """Sum of one counter over every frame type."""
        return sum(c[key] for c in self.stats.values())

