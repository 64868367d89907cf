"""Line-oriented CSV records of a run (truth, flight-computer view), flushed as they go.

A crash loses at most ``flush_period_s`` of rows: the file is flushed (and fsync'ed) on that
period, and on close.  Both processes and the offline harness write through this one class, so
their records share one format.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path


class CsvLog:
    """Append rows of named columns to ``path``.

    Parameters
    ----------
    path : path
        File to create (parents are created).
    columns : sequence of str
        Column names, written as the header.
    flush_period_s : float
        Longest time a written row may stay unflushed.
    """

    def __init__(self, path: str | Path, columns: Sequence[str], flush_period_s: float = 0.5):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        self._file = self.path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(self.columns)
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()

    def write(self, row: Mapping[str, object] | Iterable[object]) -> None:
        """Write one row (a mapping by column name, or values in column order)."""
        if isinstance(row, Mapping):
            row = [row.get(name, "") for name in self.columns]
        self._writer.writerow([_format(v) for v in row])
        now = time.monotonic()
        if now - self._last_flush >= self._flush_period_s:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        """Push buffered rows to disk."""
        if not self._file.closed:
            self._file.flush()
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if not self._file.closed:
            self.flush()
            self._file.close()

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _format(value: object) -> object:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, frozenset | set):
        return "|".join(sorted(value))
    return value
