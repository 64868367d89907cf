"""The soak's frame accounting: every frame sent matched to its receptions, per direction and
frame type.

Frame accounting, per direction and frame type
    *sent* is every frame the sender put on the bus: the fault proxy's log of the frames it
    took (``proxy_from_<node>.log``; the proxy starts before and stops after the nodes, so it
    sees every one) or, with the faults in the sending transport, the sender's own bus log.
    A frame's *index* is its position among the sent frames of its type.  Each frame a
    receiver recorded is matched to its index (same bytes as they arrive, sent before it
    arrived, the index nearest the one expected next; a corrupted frame through the fault
    log's bytes only, a dropped one never; a duplicated frame's second copy is that frame,
    and a frame a reorder fault held, not heard yet, is that frame when it comes just behind:
    a held state repeats its bytes every counter cycle, so bytes alone are ambiguous).  The
    receiver's *window* is the span of indices it received (per receiver process and sender
    process: a restarted flight computer is a new sender); frames outside it were sent while
    nobody was listening (``not_listening``: before the start, while the flight computer was
    down, after the end).  The receiver's own :class:`bus.codec.FrameDecoder` is run again
    over its recording, so its counts are the node's (and are compared with the node's
    status file when the node ended cleanly), and inside each window::

        unaccounted = sent_in_window + duplicates_injected_in_window
                      - (accepted + lost + rejected + resent_after_drop + dropped_unseen
                         + duplicated_unseen)

    which must be 0 (``rejected`` = corrupt, wrong length, unknown, duplicated, out of
    order; ``resent_after_drop`` = dropped frames the sender sent again unchanged, a lockstep
    retry, which the receiver cannot see: no gap in the alive counter; ``dropped_unseen`` =
    dropped frames before the first or after the last one the receiver accepted: no frame
    after them shows their gap; ``duplicated_unseen`` = duplicated frames at either end of the
    window of which the receiver got one copy: the other came before it listened or after).
    A frame rejected as ``replayed`` that a duplicate or reorder fault delivered after a
    newer one counts as ``replayed_by_faults``; only the others (``replayed_not_injected``)
    leave the rig's note blaming an intruder in the soak's reason.
"""

from __future__ import annotations

import bisect
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from bus.catalog import Catalog
from bus.codec import DecodedFrame, FrameDecoder

LOOKAHEAD = 400
"""Frames of a new receiver used to place its first frame among the identical ones sent."""
HELD_REACH = 8
"""How far behind the index expected next a frame held by a reorder fault is still looked for
first (it comes behind the next frame or so; a copy of its bytes is a counter cycle, 16, on)."""
MATCH_SLACK_S = 0.001
"""Tolerance of "sent before it came" (both stamps are CLOCK_MONOTONIC; the sender stamps a
frame before it goes on the wire, the proxy when it takes it)."""
REJECTED = ("corrupt", "wrong_length", "unknown", "foreign", "duplicated", "replayed",
            "out_of_order")
"""Rejection kinds of :class:`bus.codec.FrameDecoder` (``foreign`` and ``replayed`` once the
run tag and the freshness check count them; any other kind is added as it appears)."""
INJECTED = {"drop": "dropped", "duplicate": "duplicated", "corrupt": "corrupted",
            "reorder": "reordered"}
REPLAYING = ("duplicate", "reorder")
"""Faults that deliver a frame after a newer one of its type, which the receiver may reject
as ``replayed`` (a copy or a held frame behind the first it heard): the faults', not an
intruder's."""


def fault_rows(paths: list[Path], stream: str) -> dict:
    """``{(id, index): (action, data)}`` of the faults injected on ``stream``."""
    rows = {}
    for path in paths:
        if not path.exists():
            continue
        with path.open(newline="") as handle:
            for row in csv.DictReader(handle):
                if row.get("stream") == stream:
                    rows[(int(row["frame_id"]), int(row["index"]))] = (row["action"],
                                                                       row["data"])
    return rows


class _Matcher:
    """Finds the index of a received frame among the sent ones (see the module)."""

    def __init__(self, sent: list[tuple[float, int, bytes]], faults: dict) -> None:
        self.by_bytes: dict = defaultdict(list)  # (id, data as it arrives) -> [(t, index)]
        counts: dict[int, int] = defaultdict(int)
        self.times: dict[int, list[float]] = defaultdict(list)
        self.data: dict[int, list[bytes]] = defaultdict(list)  # as sent
        self.arriving: dict[int, list[bytes | None]] = defaultdict(list)  # None: dropped
        for t, ident, data in sent:
            action, corrupted = faults.get((ident, counts[ident]), ("", ""))
            arriving = (None if action == "drop" else
                        bytes.fromhex(corrupted) if action == "corrupt" and corrupted else data)
            if arriving is not None:  # a dropped frame, or a corrupted one's own bytes,
                self.by_bytes[(ident, arriving)].append((t, counts[ident]))  # never come
            self.times[ident].append(t)
            self.data[ident].append(data)
            self.arriving[ident].append(arriving)
            counts[ident] += 1
        # a duplicated frame's second copy: the index last matched, once more
        self.copies_left = {key for key, (action, _d) in faults.items() if action == "duplicate"}
        # a held frame (reorder) not heard yet: it comes just behind a newer one
        self.held_left = {key for key, (action, _d) in faults.items() if action == "reorder"}
        self.columns = {}  # (id, data) -> (send times, indices), both ascending
        for key, entries in self.by_bytes.items():
            entries.sort()
            self.columns[key] = ([e[0] for e in entries], [e[1] for e in entries])
        self.sent_per_id = dict(counts)

    def resent(self, ident: int, index: int) -> bool:
        """Whether the frame after ``index`` is the same frame sent again (a lockstep retry:
        the receiver never saw the dropped copy, nor a gap)."""
        data = self.data[ident]
        return index + 1 < len(data) and data[index + 1] == data[index]

    def receiver(self, frames: list[tuple[float, int, bytes]]) -> dict[int, int]:
        """A new receiver's expectations (index of the next frame per id).

        Its first frame of each type may have waited in the subscriber (taken late, behind
        identical frames sent since): of the candidates sent before it was taken, the one the
        receiver's next frames follow in order is chosen (ties: the latest)."""
        firsts: dict[int, list[tuple[float, bytes]]] = defaultdict(list)
        for t, ident, data in frames:
            if len(firsts[ident]) < LOOKAHEAD:
                firsts[ident].append((t, data))
        expected = {}
        for ident, rx in firsts.items():
            columns = self.columns.get((ident, rx[0][1]))
            if columns is None:
                continue
            usable = bisect.bisect_right(columns[0], rx[0][0] + MATCH_SLACK_S)
            sent, sent_t = self.arriving[ident], self.times[ident]
            best, best_score = None, -1
            for c in columns[1][max(0, usable - 100):usable]:
                p, score = c + 1, 0
                for t, data in rx[1:]:  # in order, and never received before it was sent
                    for q in range(p, min(p + 8, len(sent))):
                        if sent[q] == data and sent_t[q] <= t + MATCH_SLACK_S:
                            p, score = q + 1, score + 1
                            break
                if score >= best_score:
                    best, best_score = c, score
            if best is not None:
                expected[ident] = best
        return expected

    def match(self, t: float, ident: int, data: bytes, expected: dict[int, int]) -> int | None:
        """Index of a received frame among the candidates sent before it came: the first one
        from the index expected next, else (a late or duplicated frame) the latest one
        before that; for a receiver's first frame, the latest one sent before it came.  The
        second copy of a duplicated frame is that frame, once."""
        columns = self.columns.get((ident, data))
        if columns is None:
            return None
        times, indices = columns
        usable = bisect.bisect_right(times, t + MATCH_SLACK_S)  # sent before it came
        if not usable:
            return None
        last = expected.get(ident, 0) - 1
        if (ident, last) in self.copies_left and self.arriving[ident][last] == data:
            self.copies_left.discard((ident, last))
            return last
        if ident in expected:
            first = bisect.bisect_left(indices, expected[ident])
            behind = indices[min(first, usable) - 1] if min(first, usable) else None
            if behind is not None and (ident, behind) in self.held_left \
                    and expected[ident] - behind <= HELD_REACH:
                best = behind  # the held frame, not a copy of its bytes a cycle on
            else:
                # the next one expected or after (a gap), else the latest before it (a
                # duplicate or a late frame)
                best = indices[first] if first < usable else indices[usable - 1]
        else:  # a new receiver: the latest sent before it came (else the first after)
            before = bisect.bisect_right(times, t + MATCH_SLACK_S)
            best = indices[before - 1] if before else indices[0]
        self.held_left.discard((ident, best))
        expected[ident] = max(expected.get(ident, 0), best + 1)
        return best


def _segment_of(index: int, bounds: list[int]) -> int:
    return int(np.searchsorted(bounds, index, side="right")) - 1


def account_direction(catalog: Catalog, sent: list, faults: dict, receivers: list[dict],
                      sender_starts: list[float]) -> dict:
    """Accounting of one direction, per frame type (see the module).

    Parameters
    ----------
    catalog : Catalog
    sent : list of (t, id, data)
        Every frame sent, in order.
    faults : dict
        :func:`fault_rows` of this direction.
    receivers : list of dict
        Per receiver process: ``frames`` (its recorded receptions) and ``status``.
    sender_starts : list of float
        Monotonic start times of the sender's processes after the first (restarts).
    """
    matcher = _Matcher(sent, faults)
    bounds = {ident: [0] + [int(np.searchsorted(times, s)) for s in sender_starts]
              for ident, times in matcher.times.items()}
    rows: dict[str, dict] = {}

    def row(name: str) -> dict:
        if name not in rows:
            rows[name] = {"sent": 0, "window_sent": 0, "not_listening": 0, "received": 0,
                          "accepted": 0, "lost": 0, "rejected": dict.fromkeys(REJECTED, 0),
                          "injected": dict.fromkeys(INJECTED.values(), 0),
                          "injected_in_window": dict.fromkeys(INJECTED.values(), 0),
                          "unmatched": 0, "resent_after_drop": 0, "dropped_unseen": 0,
                          "duplicated_unseen": 0,
                          "replayed_by_faults": 0, "node": None, "replayed_final": None}
        return rows[name]

    names = {f.frame_id: f.name for f in catalog.frames.values()}
    for ident, n in matcher.sent_per_id.items():
        row(names.get(ident, f"0x{ident:03X}"))["sent"] = n
    for (ident, _index), (action, _d) in faults.items():
        row(names.get(ident, f"0x{ident:03X}"))["injected"][INJECTED[action]] += 1
    for receiver in receivers:
        decoders: dict[int, FrameDecoder] = {}
        windows: dict[tuple[int, int], list[int]] = {}
        accepted_span: dict[tuple[int, int], list[int]] = {}
        copies: dict[tuple[int, int], int] = defaultdict(int)  # (id, index) -> received
        expected = matcher.receiver(receiver["frames"])
        mine: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
        for t, ident, data in receiver["frames"]:
            index = matcher.match(t, ident, data, expected)
            name = names.get(ident, f"0x{ident:03X}")
            r = row(name)
            if index is None:
                r["unmatched"] += 1
                continue
            segment = _segment_of(index, bounds.get(ident, [0]))
            decoder = decoders.setdefault(segment, FrameDecoder(catalog))
            before = dict(decoder.stats.get(name, {}))
            result = decoder.decode(ident, data, t)
            r["received"] += 1
            copies[(ident, index)] += 1
            window = windows.setdefault((ident, segment), [index, index])
            window[0], window[1] = min(window[0], index), max(window[1], index)
            mine[name]["received"] += 1
            if isinstance(result, DecodedFrame):
                r["accepted"] += 1
                mine[name]["accepted"] += 1
                span = accepted_span.setdefault((ident, segment), [index, index])
                span[0], span[1] = min(span[0], index), max(span[1], index)
            else:
                r["rejected"][result.kind] = r["rejected"].get(result.kind, 0) + 1
                if result.kind == "replayed" and faults.get((ident, index), ("",))[0] \
                        in REPLAYING:
                    r["replayed_by_faults"] += 1
                mine[name][result.kind] += 1
            r["lost"] += decoder.stats.get(name, {}).get("lost", 0) - before.get("lost", 0)
        for (ident, segment), (first, last) in windows.items():
            r = row(names.get(ident, f"0x{ident:03X}"))
            r["window_sent"] += last - first + 1
            seen_from, seen_to = accepted_span.get((ident, segment), (last + 1, first - 1))
            for (fid, index), (action, _d) in faults.items():
                if fid == ident and first <= index <= last:
                    r["injected_in_window"][INJECTED[action]] += 1
                    if action == "drop" and matcher.resent(ident, index):
                        r["resent_after_drop"] += 1
                    elif action == "drop" and not seen_from < index < seen_to:
                        r["dropped_unseen"] += 1
                    elif action == "duplicate" and index in (first, last) \
                            and copies[(ident, index)] < 2:
                        r["duplicated_unseen"] += 1  # its other copy came before or after
        for decoder in decoders.values():
            for name, stats in decoder.stats.items():
                if stats["lost"]:
                    mine[name]["lost"] += stats["lost"]
        status = receiver.get("status") or {}
        if status.get("final"):  # the node's own counts next to the replayed ones
            for name, stats in (status.get("frames") or {}).items():
                if name in rows and stats.get("received"):
                    node = rows[name]["node"] or defaultdict(int)
                    replayed = rows[name]["replayed_final"] or defaultdict(int)
                    for key in ("received", "accepted", "lost", *REJECTED):
                        node[key] += stats.get(key, 0)
                        replayed[key] += mine[name][key]
                    rows[name]["node"], rows[name]["replayed_final"] = node, replayed
    for r in rows.values():
        r["not_listening"] = r["sent"] - r["window_sent"]
        rejected = sum(r["rejected"].values())
        r["unaccounted"] = (r["window_sent"] + r["injected_in_window"]["duplicated"]
                            - r["accepted"] - r["lost"] - rejected - r["resent_after_drop"]
                            - r["dropped_unseen"] - r["duplicated_unseen"])
        r["lost_not_injected"] = (r["lost"] - r["injected_in_window"]["dropped"]
                                  + r["resent_after_drop"] + r["dropped_unseen"])
        r["replayed_not_injected"] = r["rejected"]["replayed"] - r["replayed_by_faults"]
        if r["node"] is not None:
            r["node"], r["replayed_final"] = dict(r["node"]), dict(r["replayed_final"])
    return rows
