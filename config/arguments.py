"""Range-checked numbers for command-line options (``rig`` subcommands and node processes).

``type=number(float, gt=0)`` makes ``argparse`` refuse ``--duration 0``, ``--duration -1``,
``--duration nan`` and ``--duration inf`` with one line naming the option and the allowed range
(``argument --duration: must be a finite number > 0, got '0'``, exit code 2), before anything
runs.  Every numeric option of the project uses this one helper.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

_KINDS = {float: "a finite number", int: "a whole number"}


def number(
    kind: type = float,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> Callable[[str], float | int]:
    """An ``argparse`` ``type`` that parses ``kind`` (float or int) and checks its range.

    Parameters
    ----------
    kind : {float, int}
        What the option holds; a float must be finite (no ``nan``, ``inf``).
    gt, ge, lt, le : float, optional
        Bounds: greater than, at least, less than, at most.

    Returns
    -------
    callable
        ``str -> kind``; raises ``argparse.ArgumentTypeError`` with the allowed range.
    """
    bounds = [(">", gt), (">=", ge), ("<", lt), ("<=", le)]
    bounds = [(op, value) for op, value in bounds if value is not None]
    wanted = _KINDS[kind] + "".join(
        f"{' and' if i else ''} {op} {value:g}" for i, (op, value) in enumerate(bounds)
    )
    checks = {">": float.__gt__, ">=": float.__ge__, "<": float.__lt__, "<=": float.__le__}

    def parse(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}") from None
        if not math.isfinite(value) or not all(
            checks[op](float(value), float(limit)) for op, limit in bounds
        ):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its own messages
    return parse


#: Simulated or wall-clock seconds: finite and > 0.
seconds = number(float, gt=0)
#: A count of processes, values, ...: a whole number >= 1.
count = number(int, ge=1)
