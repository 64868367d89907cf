"""Freshness of received frames (E2E): the alive counter's state machine of one receiver.

:class:`Freshness` follows the counter sequence of every frame type and sender (``node``) and
tells, for a frame that passed the byte checks of :class:`bus.codec.FrameDecoder`, whether it
is fresh; it counts the frames lost in the gaps.

Freshness: with ``gap = (counter - last accepted counter) mod 16``, a gap of 0 is a
``duplicated`` frame when its bytes equal the last accepted frame's (a lockstep re-send,
legitimate and answered) and ``replayed`` otherwise; a counter up to :data:`BEHIND_WINDOW`
(3) behind the last accepted one (gap 13..15) is ``out_of_order`` if it was counted as lost
(a late frame) and ``replayed`` otherwise; any other gap is newer (gap - 1 frames lost).
Neither is applied.  A 4-bit counter cannot tell a frame 16 counts old from a fresh one:
the window stops replays of the last few frames, not of old recordings (Zenoh
authentication keeps those off the bus; CAN cannot).

Frames rejected for their bytes (corrupt, wrong length: :meth:`Freshness.damaged`) fill the
next gap of their type, so each fault is counted once.

Resynchronization: after :data:`RESYNC_AFTER_S` without an accepted frame of a type (its
sender was silent: killed and restarted, or stalled), a frame of that type that is not
newer (and not an exact repeat of the last one) starts its sequence anew instead of being
``replayed`` (the receiver's state machine of AUTOSAR E2E re-initializes after a timeout the
same way).  A restarted sender's counters start again at 0, and without this its first frames
would be rejected while they lie within the window behind the old sender's last.  A newer
frame after a silence counts its gap as lost, as ever.
"""

from __future__ import annotations

import collections
from collections.abc import Iterable
from dataclasses import dataclass

from bus.catalog import COUNTER_CYCLE

BEHIND_WINDOW = 3
"""A frame whose counter is 1 .. 3 behind the last accepted one arrived after a newer frame:
it is rejected as ``out_of_order`` (never applied); if the gap it fills was counted as lost,
that loss is taken back (the frame was late, not lost); one that was not counted as lost is
``replayed``.  Gaps up to 12 still count as losses."""
RESYNC_AFTER_S = 1.0
"""Silence of a frame type [s] after which its sequence starts anew (module docstring): far
longer than a lockstep re-send's wait (``bus.lockstep.timeout_s``, 0.25 s; a re-send repeats
the bytes, so it stays ``duplicated`` anyway) and shorter than any restart of a node."""


@dataclass(slots=True)
class _Sequence:
    last: int | None = None
    data: bytes = b""  # the last accepted frame's bytes (a re-send repeats them exactly)
    time: float = 0.0  # its timestamp
    missing: tuple = ()  # counters of the last gap (any of them may be the lost ones)
    unclaimed: int = 0  # frames of that gap counted as lost and not yet arrived late


class Freshness:
    """The counter sequences of one receiver, per frame type and sender.

    Parameters
    ----------
    names : iterable of str
        The frame types.
    reasons : collections.deque of str
        Where losses and resynchronizations are described (the decoder's reasons).
    resync_after_s : float
        Silence of a frame type after which its sequence starts anew (:data:`RESYNC_AFTER_S`).
    """

    __slots__ = ("_reasons", "_rejected_age", "_sequences", "_unmatched", "resync_after_s")

    def __init__(self, names: Iterable[str], reasons: collections.deque,
                 resync_after_s: float = RESYNC_AFTER_S) -> None:
        names = list(names)
        self.resync_after_s = resync_after_s
        self._reasons = reasons
        self._sequences: dict[tuple[str, int], _Sequence] = collections.defaultdict(_Sequence)
        # the bytes of corrupt frames not yet matched to a gap, and the frames accepted since
        # the newest
        self._unmatched: dict[str, list[bytes]] = {name: [] for name in names}
        self._rejected_age: dict[str, int] = dict.fromkeys(names, 0)

    def damaged(self, name: str, data: bytes) -> None:
        """Note a frame of ``name`` rejected for its bytes (corrupt or of wrong length)."""
        self._unmatched[name].append(data)
        self._rejected_age[name] = 0

    def check(self, name: str, node: int, counter: int, data: bytes, timestamp: float,
              counters: dict[str, int]) -> tuple[str, str] | None:
        """Whether a frame whose bytes passed is fresh; if so, it becomes the last accepted.

        Parameters
        ----------
        name : str
        node : int
            The sender (the ``node`` signal's count, 0 for frames without one).
        counter : int
            The frame's alive counter.
        data : bytes
        timestamp : float
            Reception time (monotonic seconds).
        counters : dict of str to int
            The decoder's counters of the frame type: frames lost in a gap are added to (and
            a late one's taken back from) its ``lost``.

        Returns
        -------
        tuple of (str, str) or None
            ``None`` for a fresh frame, else the rejection's kind (``duplicated``,
            ``out_of_order`` or ``replayed``) and its reason.
        """
        sequence = self._sequences[(name, node)]
        last = sequence.last
        if last is not None:
            gap = (counter - last) % COUNTER_CYCLE
            if gap == 0 and data == sequence.data:
                return "duplicated", f"frame {name!r}: counter {counter} repeated (duplicate frame)"
            if (gap == 0 or gap >= COUNTER_CYCLE - BEHIND_WINDOW) \
                    and timestamp - sequence.time > self.resync_after_s:
                # not newer, but after a silence of its sender (restarted?): start anew
                self._reasons.append(f"frame {name!r}: sequence resynchronized at counter "
                                     f"{counter} after {timestamp - sequence.time:.3f} s "
                                     f"without one")
                gap = 1
                sequence.missing, sequence.unclaimed = (), 0
            if gap == 0 or gap >= COUNTER_CYCLE - BEHIND_WINDOW:
                if gap and sequence.unclaimed and counter in sequence.missing:
                    # late, not lost: take the loss back
                    sequence.missing = tuple(c for c in sequence.missing if c != counter)
                    sequence.unclaimed -= 1
                    counters["lost"] -= 1
                    return "out_of_order", (f"frame {name!r}: counter {counter} behind {last} "
                                            f"(arrived late)")
                return "replayed", (f"frame {name!r}: counter {counter} not newer than the last "
                                    f"accepted {last} (replayed frame)")
            if gap != 1:
                self._gap(name, sequence, counter, gap, counters)
            else:
                sequence.missing, sequence.unclaimed = (), 0
            unmatched = self._unmatched[name]
            if unmatched:  # (nothing more on the path of a clean frame)
                if gap == 1:
                    # a corrupt frame may have overtaken a late one (``0, 2 corrupt, 1, 3``):
                    # its gap comes after up to BEHIND_WINDOW frames of the next counter
                    self._rejected_age[name] += 1
                    if self._rejected_age[name] > BEHIND_WINDOW:
                        unmatched.clear()
                # damaged copies of this very frame (one bit flipped, or cut short) arrived
                # beside it: they stand for no lost frame
                unmatched[:] = [bad for bad in unmatched if not _damaged_copy(bad, data)]
        else:  # the first frame: the corrupt ones before it are taken as earlier ones
            self._unmatched[name].clear()
        sequence.last = counter
        sequence.data = data
        sequence.time = timestamp
        return None

    def _gap(self, name: str, sequence: _Sequence, counter: int, gap: int,
             counters: dict[str, int]) -> None:
        """Count the frames missing before ``counter`` (a jump of ``gap`` > 1)."""
        # frames rejected as corrupt (not yet matched to a gap) fill the gap: each fault is
        # counted once
        unmatched = self._unmatched[name]
        filled = min(gap - 1, len(unmatched))
        del unmatched[:filled]
        missing = gap - 1 - filled
        # which of the gap's counters were the corrupt ones is unknown (their CRC failed): a
        # late frame with any of them may claim one of the losses
        sequence.missing = tuple((counter - 1 - i) % COUNTER_CYCLE for i in range(gap - 1))
        sequence.unclaimed = missing
        if missing:
            counters["lost"] += missing
            self._reasons.append(
                f"frame {name!r}: counter jumped {sequence.last} -> {counter}, "
                f"{missing} frame(s) lost"
            )


def _damaged_copy(bad: bytes, good: bytes) -> bool:
    """Whether a rejected frame is ``good`` with one bit flipped or cut to another length."""
    if len(bad) != len(good):
        return good.startswith(bad) or bad.startswith(good)
    return (int.from_bytes(bad, "big") ^ int.from_bytes(good, "big")).bit_count() == 1
