"""Line-oriented CSV records of a run (truth, flight-computer view), flushed as they go.

A crash loses at most ``flush_period_s`` of rows: the file is flushed (and fsync'ed) on that
period, and on close.  Both processes and the offline harness write through this one class, so
their records share one format: every cell of a numeric column is a plain decimal float or
integer (``repr`` of a Python number, NumPy scalars included), a value that does not apply
(``None`` or ``""``: no timing in lockstep, a state the sensors do not measure) is ``nan``, so
``numpy.genfromtxt(path, delimiter=",", names=True)`` and ``float()`` over the ``csv`` module's
cells both read every numeric column.  Text columns (declared with ``text``) hold strings; a
set of names is written ``a|b``.  ``genfromtxt`` knows neither quotes nor line breaks inside a
cell and ends a line at ``#``, so a text cell's commas become ``;``, its line breaks spaces and
its ``#`` ``no.`` (the JSON status files keep the full text).
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np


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
    text : sequence of str
        The columns that hold text (all others are numeric).
    """

    def __init__(self, path: str | Path, columns: Sequence[str], flush_period_s: float = 0.5,
                 text: Sequence[str] = ()):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        unknown = set(text) - set(self.columns)
        if unknown:
            raise ValueError(f"{self.path.name}: text columns {sorted(unknown)} are not columns")
        self._numeric = [name not in text for name in self.columns]
        self._file = self.path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(self.columns)
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()

    def write(self, row: Mapping[str, object] | Iterable[object]) -> None:
        """Write one row (a mapping by column name, or values in column order)."""
        if isinstance(row, Mapping):
            row = [row.get(name, "") for name in self.columns]
        cells = list(row)
        numeric = self._numeric + [True] * (len(cells) - len(self._numeric))
        self._writer.writerow([_format(v, n) for v, n in zip(cells, numeric, strict=False)])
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


def _format(value: object, numeric: bool) -> object:
    """One cell: NumPy scalars as Python numbers, floats by ``repr``, missing numbers ``nan``."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, frozenset | set):
        value = "|".join(sorted(value))
    if value is None or value == "":
        return "nan" if numeric else ""
    if isinstance(value, str):
        return plain_text(value)
    return value


_PLAIN_TEXT = str.maketrans({",": ";", "\n": " ", "\r": " ", "#": "no."})


def plain_text(text: str) -> str:
    """``text`` as a text cell stores it (no commas, line breaks or ``#``: see the module)."""
    return text.translate(_PLAIN_TEXT)
