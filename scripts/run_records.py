"""A run's CSV records as arrays, and the pairing of the controls sent with those received."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from bus.codec import COUNTER_MODULO


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Numeric columns of a record (blank -> NaN); a torn last line is dropped.

    Non-numeric columns (``saturated``) are returned as arrays of strings.
    """
    if not path.exists():
        return {}
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return {}
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    columns: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        values = [r[i] for r in body]
        try:
            columns[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            columns[name] = np.array(values, dtype=object)
    return columns


COUNTER_CYCLE = COUNTER_MODULO
"""Sends after which an alive counter repeats."""
FC_SEND_COLUMNS = ("counter", "sample_mono_s", "sent_mono_s")
"""The columns of ``fc.csv`` that :func:`match_controls` pairs receptions with."""


def fc_sends(run_dir: Path, fc: dict | None = None) -> dict[str, np.ndarray]:
    """:data:`FC_SEND_COLUMNS` of every flight computer of a run: ``fc.csv`` (``fc`` if it
    was read already) and those of the flight computers restarted into ``fc-restart-<n>/``
    (``rig soak --kill-fc``)."""
    first = read_csv(run_dir / "fc.csv") if fc is None else fc
    parts = [first, *(read_csv(p) for p in sorted(run_dir.glob("fc-restart-*/fc.csv")))]
    parts = [p for p in parts if all(c in p for c in FC_SEND_COLUMNS)]
    if not parts:
        return {}
    return {c: np.concatenate([p[c] for p in parts]) for c in FC_SEND_COLUMNS}


def match_controls(fc: dict, rx: dict) -> dict[str, np.ndarray]:
    """Pair each plant reception with the flight computer's send of the same counter.

    The send is the last one of that counter before the reception, among the last
    :data:`COUNTER_CYCLE` sends and no longer ago than that many of the sends' median
    intervals: an older frame cannot be told from a later one of the same counter (after a
    flight computer died, say, the frames of the next one would pair with its last ones).

    Returns arrays ``sample_to_apply``, ``sample_to_rx``, ``send_to_rx`` [s] (one per
    matched reception) and ``unmatched`` (count, as a 0-d array).
    """
    out = {"sample_to_apply": [], "sample_to_rx": [], "send_to_rx": []}
    unmatched = 0
    if not fc or not rx or "sent_mono_s" not in fc:
        return {k: np.array(v) for k, v in out.items()} | {"unmatched": np.array(0)}
    sent = fc["sent_mono_s"]
    order = np.argsort(sent)
    sent_sorted = sent[order]
    cycle_s = (COUNTER_CYCLE * float(np.median(np.diff(sent_sorted))) if sent.size > 1
               else np.inf)
    for counter, rx_s, applied_s in zip(rx["counter"], rx["rx_mono_s"], rx["applied_mono_s"],
                                        strict=True):
        last = int(np.searchsorted(sent_sorted, rx_s, side="right"))
        found = None
        for j in range(last - 1, max(-1, last - COUNTER_CYCLE - 1), -1):
            row = order[j]
            if fc["counter"][row] == counter:
                found = row
                break
        if found is not None and rx_s - sent[found] > cycle_s:
            found = None
        if found is None:
            unmatched += 1
            continue
        out["sample_to_apply"].append(applied_s - fc["sample_mono_s"][found])
        out["sample_to_rx"].append(rx_s - fc["sample_mono_s"][found])
        out["send_to_rx"].append(rx_s - sent[found])
    return {k: np.array(v) for k, v in out.items()} | {"unmatched": np.array(unmatched)}
