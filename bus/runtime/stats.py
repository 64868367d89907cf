"""Lateness statistics of a deadline loop: percentiles, overruns, a running summary."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def overruns_of(lateness_s: np.ndarray, period_s: float, missed=None) -> int:
    """Missed deadlines: the ``missed`` flags if recorded, else iterations late by >= a period.

    The fallback (no flags) undercounts a stall of ``m`` periods by about one.
    """
    if missed is not None:
        return int(np.asarray(missed, dtype=float)[np.isfinite(lateness_s)].sum())
    return int((np.asarray(lateness_s, dtype=float) >= period_s).sum())


def distribution(values: Iterable[float] | np.ndarray) -> dict[str, float | int | None]:
    """``count``, ``p50_s``, ``p99_s``, ``p999_s``, ``max_s``, ``mean_s`` of a sample [s].

    Empty samples give ``count = 0`` and ``None`` figures.
    """
    array = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        return {"count": 0, "p50_s": None, "p99_s": None, "p999_s": None, "max_s": None,
                "mean_s": None}
    p50, p99, p999 = np.percentile(array, [50.0, 99.0, 99.9])
    return {"count": int(array.size), "p50_s": float(p50), "p99_s": float(p99),
            "p999_s": float(p999), "max_s": float(array.max()), "mean_s": float(array.mean())}


def lateness_summary(
    lateness_s: np.ndarray | Sequence[float], period_s: float, missed=None
) -> dict:
    """Timing figures of a deadline loop from the lateness of each iteration [s].

    Parameters
    ----------
    lateness_s : array (N,)
        Lateness of each iteration [s] (NaN entries are ignored).
    period_s : float
    missed : array (N,) of bool, optional
        Per iteration: its deadline had passed before the loop waited (see the module).

    Returns
    -------
    dict
        :func:`distribution` figures plus ``period_s``, ``overruns`` (missed deadlines),
        ``overrun_fraction`` (per iteration) and ``late_steps`` (iterations late by a
        period or more).
    """
    raw = np.asarray(lateness_s, dtype=float)
    overruns = overruns_of(raw, period_s, missed)
    array = raw[np.isfinite(raw)]
    figures = distribution(array)
    figures.update(
        period_s=period_s,
        overruns=overruns,
        overrun_fraction=(overruns / array.size) if array.size else None,
        late_steps=int((array >= period_s).sum()),
    )
    return figures


class LatenessStats:
    """Running lateness figures of one loop (cheap to update, summarized on demand).

    Parameters
    ----------
    period_s : float
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._values: list[float] = []
        self._missed: list[bool] = []
        self.overruns = 0
        self.max_s = 0.0

    def add(self, lateness_s: float, missed: bool | int) -> None:
        """Record one iteration's lateness [s] and the deadlines it missed (a flag, or a
        count when skipped deadlines are attributed to it: :meth:`DeadlineClock.wait_skipping`)."""
        self._values.append(lateness_s)
        self._missed.append(missed)
        self.overruns += missed
        if lateness_s > self.max_s:
            self.max_s = lateness_s

    @property
    def count(self) -> int:
        """Iterations recorded."""
        return len(self._values)

    def summary(self) -> dict:
        """:func:`lateness_summary` of everything recorded."""
        return lateness_summary(np.asarray(self._values), self.period_s,
                                np.asarray(self._missed))

