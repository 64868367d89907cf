"""A run's CSV records as arrays, and the pairing of the controls sent with those received."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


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


def match_controls(fc: dict, rx: dict) -> dict[str, np.ndarray]:
    """Pair each plant reception with the flight computer's send of the same counter.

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
    for counter, rx_s, applied_s in zip(rx["counter"], rx["rx_mono_s"], rx["applied_mono_s"],
                                        strict=True):
        last = int(np.searchsorted(sent_sorted, rx_s, side="right"))
        found = None
        for j in range(last - 1, max(-1, last - 17), -1):
            row = order[j]
            if fc["counter"][row] == counter:
                found = row
                break
        if found is None:
            unmatched += 1
            continue
        out["sample_to_apply"].append(applied_s - fc["sample_mono_s"][found])
        out["sample_to_rx"].append(rx_s - fc["sample_mono_s"][found])
        out["send_to_rx"].append(rx_s - sent[found])
    return {k: np.array(v) for k, v in out.items()} | {"unmatched": np.array(unmatched)}
