"""Scripted, seeded transport faults: the spec, the fault model and the delivery scheduler.

A fault spec is a comma-separated string (``drop=0.01,burst=5,delay=2ms,jitter=1ms,
duplicate=0.005,reorder=0.005,corrupt=0.005``) or a YAML file holding a mapping with the same
keys.  :class:`FaultModel` decides, frame by frame and from its own seeded random stream, what
happens to each frame of one direction; :class:`FaultScheduler` delivers the surviving frames
at their due times from a thread.  Both the fault proxy (:mod:`bus.fault_proxy`) and the
sending-transport injection (:class:`FaultInjectingTransport`) use them, so a seed gives the
same decisions wherever the faults are injected.

At most one fault hits a frame (drop, corruption, duplication or reordering; delay and jitter
apply to every frame): each fault is then counted once by the receiver's decoder, and every
injected fault is logged with the frame's index (per frame type, in the order the sender sent
them) in the fault log, so a soak can account for every frame.

Delay and jitter keep the order of the frames of one type (a frame is never due before the one
before it); only ``reorder`` swaps a frame with the next one of its type (it is held until that
one has gone, or :data:`REORDER_HOLD_S`; a dropped or corrupted next one does not overtake
it).  Bursts are limited (:data:`MAX_BURST`), and so is any run of frames the receiver does
not get in their place (dropped, corrupted or held back: :data:`MAX_UNSEEN`), so that the
4-bit alive counter still tells every gap from a replay whatever the rates: the frame after
such a run passes unchanged.
"""

from __future__ import annotations

import csv
import heapq
import json
import os
import random
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

from bus.freshness import BEHIND_WINDOW, COUNTER_MODULO
from bus.status_file import write_json_atomic
from bus.transport import ReceivedFrame, Transport
from config.errors import ConfigError
from config.yaml_io import read_yaml

MAX_BURST = 5
"""Longest burst of dropped frames: two bursts back to back (10 frames) still leave a gap the
4-bit alive counter tells apart from a frame that is a few counts behind (late or replayed:
the decoder's window is 3 to 4 counts)."""
MAX_UNSEEN = COUNTER_MODULO - BEHIND_WINDOW - 2
"""Longest run of frames of one type that do not reach the receiver in their place (dropped,
corrupted, or held back for reordering); the next one passes.  The receiver's next accepted
frame then jumps the counter by at most ``MAX_UNSEEN + 1``, which it counts as a gap; one
more and the jump would look like a frame up to :data:`bus.freshness.BEHIND_WINDOW` behind (a
replay)."""
MAX_RATE = 0.5
"""Largest probability of any one fault per frame."""
MAX_DELAY_S = 1.0
"""Largest delay or jitter."""
REORDER_HOLD_S = 0.02
"""A frame held back for reordering goes after the next frame of its type, or after this."""
RATE_KEYS = ("drop", "duplicate", "reorder", "corrupt")
TIME_KEYS = ("delay", "jitter")
KEYS = (*RATE_KEYS, "burst", *TIME_KEYS)
FAULT_ENV = "HILRIG_FAULTS"
"""Environment variable naming a fault plan (JSON) that :func:`bus.transport.open_transport`
applies in the sending transport (see :func:`injection_from_env`)."""
_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


@dataclass(frozen=True)
class FaultSpec:
    """What to inject on every frame of a direction.

    Attributes
    ----------
    drop : float
        Probability that a frame starts a burst of dropped frames (0 .. 0.5).
    burst : int
        Frames dropped per drop event (1 .. :data:`MAX_BURST`).
    delay, jitter : float
        Every frame is delayed by ``delay`` plus a uniform draw in ``[-jitter, jitter]``
        (never below zero), seconds (0 .. 1).
    duplicate, reorder, corrupt : float
        Probability that a frame is sent twice, swapped with the next one of its type, or
        sent with one bit flipped (a random bit of a random byte).
    """

    drop: float = 0.0
    burst: int = 1
    delay: float = 0.0
    jitter: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0

    @property
    def active(self) -> bool:
        """Whether the spec changes anything."""
        return any((self.drop, self.delay, self.jitter, self.duplicate, self.reorder,
                    self.corrupt))

    def as_dict(self) -> dict:
        """The spec as plain numbers (seconds for delay and jitter)."""
        return asdict(self)

    def __str__(self) -> str:
        parts = []
        for key in KEYS:
            value = getattr(self, key)
            if key == "burst" and not self.drop:
                continue
            if value:
                parts.append(f"{key}={value * 1e3:g}ms" if key in TIME_KEYS else f"{key}={value:g}")
        return ",".join(parts) or "none"


def _duration(key: str, text: object, origin: str) -> float:
    if isinstance(text, int | float) and not isinstance(text, bool):
        return float(text)
    value = str(text).strip().lower()
    for unit in ("ms", "us", "s"):
        if value.endswith(unit):
            number = value[: -len(unit)]
            break
    else:
        number, unit = value, "s"
    try:
        return float(number) * _UNITS[unit]
    except ValueError:
        raise ConfigError(f"{origin}: {key}={text!r} is not a duration (e.g. 2ms, 0.5s, "
                          f"100us; allowed 0 .. {MAX_DELAY_S:g} s)") from None


def _checked(values: Mapping[str, object], origin: str) -> FaultSpec:
    out: dict = {}
    for key, raw in values.items():
        if key not in KEYS:
            raise ConfigError(f"{origin}: unknown fault {key!r}; allowed keys: {', '.join(KEYS)}")
        if key in TIME_KEYS:
            value = _duration(key, raw, origin)
            if not 0.0 <= value <= MAX_DELAY_S:
                raise ConfigError(f"{origin}: {key}={raw} out of range (allowed 0 .. "
                                  f"{MAX_DELAY_S * 1e3:g} ms)")
        elif key == "burst":
            try:
                value = int(str(raw))
            except ValueError:
                raise ConfigError(f"{origin}: burst={raw!r} is not a whole number "
                                  f"(allowed 1 .. {MAX_BURST})") from None
            if not 1 <= value <= MAX_BURST:
                raise ConfigError(f"{origin}: burst={raw} out of range (allowed 1 .. "
                                  f"{MAX_BURST}: longer bursts wrap the 4-bit alive counter)")
        else:
            try:
                value = float(str(raw))
            except ValueError:
                raise ConfigError(f"{origin}: {key}={raw!r} is not a probability "
                                  f"(allowed 0 .. {MAX_RATE:g})") from None
            if not 0.0 <= value <= MAX_RATE:  # also refuses NaN
                raise ConfigError(f"{origin}: {key}={raw} out of range (allowed 0 .. "
                                  f"{MAX_RATE:g})")
        out[key] = value
    total = sum(out.get(k, 0.0) for k in RATE_KEYS)
    if total > 1.0:
        raise ConfigError(f"{origin}: drop + duplicate + reorder + corrupt = {total:g} > 1 "
                          f"(at most one fault hits a frame)")
    return FaultSpec(**out)


def parse_faults(spec: str | os.PathLike | Mapping | None) -> FaultSpec:
    """A :class:`FaultSpec` from ``key=value,...``, a YAML file or a mapping.

    Raises
    ------
    ConfigError
        Unknown key, bad value or value out of range (naming the key and the allowed range).
    """
    if spec is None or spec == "" or spec == "none":
        return FaultSpec()
    if isinstance(spec, Mapping):
        return _checked(spec, "faults")
    text = str(spec)
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or (path.exists() and path.is_file()):
        data = read_yaml(path)  # refuses a key given twice, naming its lines
        if data is None:
            return FaultSpec()
        if not isinstance(data, dict):
            raise ConfigError(f"faults file {path}: expected a mapping of {', '.join(KEYS)}")
        return _checked(data, f"faults file {path}")
    values: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value.strip():
            raise ConfigError(f"--faults: {item!r} is not key=value (keys: {', '.join(KEYS)})")
        key = key.strip()
        if key in values:
            raise ConfigError(f"--faults: {key!r} given twice ({key}={values[key]} and "
                              f"{key}={value.strip()}); give each key once")
        values[key] = value.strip()
    return _checked(values, "--faults")


# ---------------------------------------------------------------------------- decisions
@dataclass
class Decision:
    """What happens to one frame.

    Attributes
    ----------
    index : int
        The frame's index among the frames of its type in this direction (0-based).
    action : str
        ``pass``, ``drop``, ``duplicate``, ``reorder`` or ``corrupt``.
    copies : list of (float, bytes)
        ``(delay_s, data)`` of each copy to deliver (empty for a dropped frame).
    """

    index: int
    action: str
    copies: list = field(default_factory=list)


class FaultModel:
    """Seeded fault decisions for one direction (see the module).

    Parameters
    ----------
    spec : FaultSpec
    seed : int
    stream : str
        Name of the direction (``plant->flight_computer``); each stream draws from its own
        generator seeded by ``(seed, stream)``, so the decisions do not depend on how the
        two directions interleave.
    """

    def __init__(self, spec: FaultSpec, seed: int, stream: str) -> None:
        self.spec = spec
        self.rng = random.Random(f"{seed}/{stream}")
        self.index: dict[int, int] = defaultdict(int)
        self._burst_left: dict[int, int] = defaultdict(int)
        self._unseen: dict[int, int] = defaultdict(int)  # the current run (MAX_UNSEEN)
        self._last_delay = 0.0

    def decide(self, arbitration_id: int, data: bytes) -> Decision:
        """The fate of the next frame of ``arbitration_id``: the drawn one, or ``pass`` after
        :data:`MAX_UNSEEN` unseen frames (the random draws are made either way, so the
        generator's stream stays the same)."""
        decision = self._draw(arbitration_id, data)
        if decision.action in ("drop", "corrupt", "reorder"):
            if self._unseen[arbitration_id] < MAX_UNSEEN:
                self._unseen[arbitration_id] += 1
                return decision
            self._burst_left[arbitration_id] = 0
            decision = Decision(decision.index, "pass", [(self._last_delay, data)])
        self._unseen[arbitration_id] = 0
        return decision

    def _draw(self, arbitration_id: int, data: bytes) -> Decision:
        spec, rng = self.spec, self.rng
        index = self.index[arbitration_id]
        self.index[arbitration_id] = index + 1
        delay = spec.delay
        if spec.jitter:
            delay = max(0.0, delay + rng.uniform(-spec.jitter, spec.jitter))
        self._last_delay = delay
        if self._burst_left[arbitration_id]:
            self._burst_left[arbitration_id] -= 1
            return Decision(index, "drop")
        draw = rng.random()
        if draw < spec.drop:
            self._burst_left[arbitration_id] = spec.burst - 1
            return Decision(index, "drop")
        draw -= spec.drop
        if draw < spec.corrupt and data:
            byte = rng.randrange(len(data))
            flipped = bytearray(data)
            flipped[byte] ^= 1 << rng.randrange(8)
            return Decision(index, "corrupt", [(delay, bytes(flipped))])
        draw -= spec.corrupt
        if draw < spec.duplicate:
            return Decision(index, "duplicate", [(delay, data), (delay, data)])
        draw -= spec.duplicate
        if draw < spec.reorder:
            return Decision(index, "reorder", [(delay, data)])
        return Decision(index, "pass", [(delay, data)])


COUNT_KEYS = ("frames", "delivered", "dropped", "duplicated", "corrupted", "reordered",
              "pending")
"""Per frame type counts of an injector: frames taken, copies delivered, faults, and copies
still waiting at the close (never delivered)."""


class FaultLog:
    """The injector's records: counts per frame type and one CSV row per injected fault.

    Parameters
    ----------
    csv_path : path or None
        ``stream, frame_id, index, action, data`` of every fault (flushed by :meth:`flush`).
    """

    COLUMNS = ("stream", "frame_id", "index", "action", "data")

    def __init__(self, csv_path: str | os.PathLike | None) -> None:
        self.counts: dict[str, dict[int, dict[str, int]]] = defaultdict(
            lambda: defaultdict(lambda: dict.fromkeys(COUNT_KEYS, 0)))
        self._lock = threading.Lock()
        self._file = None
        if csv_path is not None:
            self._file = Path(csv_path).open("w", newline="")
            self._writer = csv.writer(self._file)
            self._writer.writerow(self.COLUMNS)

    def taken(self, stream: str, arbitration_id: int, decision: Decision) -> None:
        """Count a decision (and log it unless it is ``pass``)."""
        key = {"drop": "dropped", "duplicate": "duplicated", "corrupt": "corrupted",
               "reorder": "reordered"}.get(decision.action)
        with self._lock:
            row = self.counts[stream][arbitration_id]
            row["frames"] += 1
            if key:
                row[key] += 1
                if self._file is not None:
                    data = decision.copies[0][1].hex() if decision.action == "corrupt" else ""
                    self._writer.writerow((stream, arbitration_id, decision.index,
                                           decision.action, data))

    def delivered(self, stream: str, arbitration_id: int, n: int = 1) -> None:
        with self._lock:
            self.counts[stream][arbitration_id]["delivered"] += n

    def pending(self, stream: str, arbitration_id: int, n: int = 1) -> None:
        with self._lock:
            self.counts[stream][arbitration_id]["pending"] += n

    def snapshot(self) -> dict:
        """``{stream: {frame id (hex): counts}}``."""
        with self._lock:
            return {s: {f"0x{i:03X}": dict(c) for i, c in ids.items()}
                    for s, ids in self.counts.items()}

    def flush(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.flush()

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


class FaultScheduler:
    """Delivers decided frames at their due times from one thread, per-type order kept.

    Parameters
    ----------
    deliver : callable (stream, arbitration_id, data) -> None
        Puts one copy on the wire (called from the scheduler's thread).
    log : FaultLog
    """

    def __init__(self, deliver: Callable[[str, int, bytes], None], log: FaultLog) -> None:
        self._deliver = deliver
        self._log = log
        self._heap: list = []
        self._seq = 0
        self._last_due: dict[tuple[str, int], float] = {}
        self._held: dict[tuple[str, int], tuple[int, bytes]] = {}  # key -> (token, data)
        self._cond = threading.Condition()
        self._stopped = False
        self.errors: list[str] = []
        self._thread = threading.Thread(target=self._run, name="fault-scheduler", daemon=True)
        self._thread.start()

    def submit(self, stream: str, arbitration_id: int, decision: Decision) -> None:
        """Schedule the copies of one decided frame."""
        self._log.taken(stream, arbitration_id, decision)
        key = (stream, arbitration_id)
        now = time.monotonic()
        with self._cond:
            held = self._held.pop(key, None)
            if held is not None and decision.action == "corrupt":
                # only a clean frame overtakes a held one: the receiver cannot read a corrupt
                # frame's counter, so one ahead of a held frame would stand for a frame of the
                # gap before it, and a fault would be counted twice
                self._push(max(now, self._last_due.get(key, 0.0)), stream, arbitration_id,
                           held[1], False)
                held = None
            for delay, data in decision.copies:
                if decision.action == "reorder" and held is None:
                    token = self._push(now + REORDER_HOLD_S, stream, arbitration_id, data, True)
                    self._held[key] = (token, data)
                    continue
                self._push(max(now + delay, self._last_due.get(key, 0.0)), stream,
                           arbitration_id, data, False)
            if held is not None:  # the held frame goes right after this one
                self._push(self._last_due.get(key, now), stream, arbitration_id, held[1], False)
            self._cond.notify()

    def _push(self, due: float, stream: str, arbitration_id: int, data: bytes,
              held: bool) -> int:
        self._seq += 1
        if not held:
            self._last_due[(stream, arbitration_id)] = due
        heapq.heappush(self._heap, (due, self._seq, stream, arbitration_id, data, held))
        return self._seq

    def _run(self) -> None:
        while True:
            with self._cond:
                while True:
                    if self._stopped:
                        return
                    if self._heap and self._heap[0][0] <= time.monotonic():
                        _, seq, stream, arbitration_id, data, held = heapq.heappop(self._heap)
                        key = (stream, arbitration_id)
                        if held:
                            if self._held.get(key, (None,))[0] != seq:
                                continue  # released early, after the frame that overtook it
                            del self._held[key]
                        break
                    timeout = None if not self._heap else self._heap[0][0] - time.monotonic()
                    self._cond.wait(timeout)
            try:
                self._deliver(stream, arbitration_id, data)
                self._log.delivered(stream, arbitration_id)
            except Exception as exc:  # the peer side is gone: count it, keep going
                self.errors.append(f"{stream} 0x{arbitration_id:03X}: {exc}")
                self._log.pending(stream, arbitration_id)

    def close(self, drain_s: float = 0.5) -> None:
        """Deliver what is due within ``drain_s``, then stop; the rest counts as pending."""
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline:
            with self._cond:
                if not self._heap:
                    break
            time.sleep(0.005)
        with self._cond:
            self._stopped = True
            for _due, seq, stream, arbitration_id, _data, held in self._heap:
                if not held or self._held.get((stream, arbitration_id), (None,))[0] == seq:
                    self._log.pending(stream, arbitration_id)
            self._heap.clear()
            self._cond.notify()
        self._thread.join(timeout=2.0)


# ---------------------------------------------------------------------------- plans
@dataclass(frozen=True)
class FaultPlan:
    """Faults for one run: the spec, the seed, and where their records go.

    Attributes
    ----------
    spec : FaultSpec
    seed : int
    directory : str
        Where the injector writes ``faults_<who>.csv`` and ``faults_<who>.json``.
    """

    spec: FaultSpec
    seed: int
    directory: str

    def to_json(self) -> str:
        return json.dumps({"spec": self.spec.as_dict(), "seed": self.seed,
                           "directory": self.directory})

    @classmethod
    def from_json(cls, text: str) -> FaultPlan:
        data = json.loads(text)
        return cls(FaultSpec(**data["spec"]), int(data["seed"]), str(data["directory"]))


def stream_name(sender_role: str) -> str:
    """The direction of frames sent by ``sender_role``."""
    return f"{sender_role}->" + ("flight_computer" if sender_role == "plant" else "plant")


def injection_from_env(transport, role: str):
    """Wrap ``transport`` in a :class:`FaultInjectingTransport` if :data:`FAULT_ENV` asks.

    The variable holds a :class:`FaultPlan` as JSON (set by ``rig soak --fault-site sender``
    in the nodes' environment).  Without it the transport is returned unchanged.
    """
    text = os.environ.get(FAULT_ENV)
    if not text:
        return transport
    return FaultInjectingTransport(transport, FaultPlan.from_json(text), role)


class FaultInjectingTransport(Transport):
    """Faults in the sending transport: frames pass a :class:`FaultModel` before the wire.

    The recorder of the outer transport records what the node sent (before the faults);
    what was injected is in ``faults_<role>-<pid>.csv`` / ``.json`` of the plan's directory
    (rewritten every 0.5 s and at the close).

    Parameters
    ----------
    inner : Transport
        The real transport (without a recorder).
    plan : FaultPlan
    role : str
        The sending node.
    """

    name = "faulty"

    def __init__(self, inner, plan: FaultPlan, role: str) -> None:
        super().__init__(inner.recorder)
        inner.recorder = None
        self.inner = inner
        self.name = f"{inner.name}+faults"
        self.stream = stream_name(role)
        directory = Path(plan.directory)
        directory.mkdir(parents=True, exist_ok=True)
        name = f"faults_{role}-{os.getpid()}"  # a restarted node writes its own files
        self._json = directory / f"{name}.json"
        self.log = FaultLog(directory / f"{name}.csv")
        self.model = FaultModel(plan.spec, plan.seed, self.stream)
        self.plan = plan
        self._lock = threading.Lock()
        self.scheduler = FaultScheduler(self._wire, self.log)
        self._next_dump = 0.0

    def _wire(self, _stream: str, arbitration_id: int, data: bytes) -> None:
        with self._lock:
            self.inner.send(ReceivedFrame(arbitration_id, data, 0.0))

    def _send(self, arbitration_id: int, data: bytes) -> None:
        self.scheduler.submit(self.stream, arbitration_id,
                              self.model.decide(arbitration_id, data))
        now = time.monotonic()
        if now >= self._next_dump:
            self._next_dump = now + 0.5
            self._dump()

    def _dump(self, final: bool = False) -> None:
        self.log.flush()
        write_json_atomic(self._json, {"site": "sender", "stream": self.stream,
                                       "spec": self.plan.spec.as_dict(), "seed": self.plan.seed,
                                       "final": final, "counts": self.log.snapshot()})

    def _recv(self, timeout):
        return self.inner.recv(timeout)

    def _connected(self) -> bool:
        return self.inner._connected()

    def _close(self) -> None:
        try:
            self.scheduler.close()
            self._dump(final=True)
            self.log.close()
        finally:
            self.inner.close()
