"""Scripted, seeded transport faults: the fault model, its log and the delivery scheduler.

:class:`FaultModel` decides, frame by frame and from its own seeded random stream, what
happens to each frame of one direction under a :class:`~bus.fault_spec.FaultSpec`;
:class:`FaultScheduler` delivers the surviving frames at their due times from a thread.  Both
the fault proxy (:mod:`bus.fault_proxy`) and the sending-transport injection
(:class:`bus.fault_injection.FaultInjectingTransport`) use them, so a seed gives the same
decisions wherever the faults are injected.

At most one fault hits a frame (drop, corruption, duplication or reordering; delay and jitter
apply to every frame): each fault is then counted once by the receiver's decoder, and every
injected fault is logged with the frame's index (per frame type, in the order the sender sent
them) in the fault log, so a soak can account for every frame.

Delay and jitter keep the order of the frames of one type (a frame is never due before the one
before it); only ``reorder`` swaps a frame with the next one of its type (it is held until that
one has gone, or :data:`REORDER_HOLD_S`; a dropped or corrupted next one does not overtake
it).  Bursts are limited (:data:`bus.fault_spec.MAX_BURST`), and so is any run of frames the
receiver does not get in their place (dropped, corrupted or held back: :data:`MAX_UNSEEN`), so
that the 4-bit alive counter still tells every gap from a replay whatever the rates: the frame
after such a run passes unchanged.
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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bus.catalog import COUNTER_CYCLE
from bus.fault_spec import FaultSpec
from bus.freshness import BEHIND_WINDOW

MAX_UNSEEN = COUNTER_CYCLE - BEHIND_WINDOW - 2
"""Longest run of frames of one type that do not reach the receiver in their place (dropped,
corrupted, or held back for reordering); the next one passes.  The receiver's next accepted
frame then jumps the counter by at most ``MAX_UNSEEN + 1``, which it counts as a gap; one
more and the jump would look like a frame up to :data:`bus.freshness.BEHIND_WINDOW` behind (a
replay)."""
REORDER_HOLD_S = 0.02
"""A frame held back for reordering goes after the next frame of its type, or after this."""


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
        return cls(FaultSpec.model_validate(data["spec"]), int(data["seed"]),
                   str(data["directory"]))


def stream_name(sender_role: str) -> str:
    """The direction of frames sent by ``sender_role``."""
    return f"{sender_role}->" + ("flight_computer" if sender_role == "plant" else "plant")
