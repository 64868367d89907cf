"""Output of the ``rig`` subcommands: JSON on stdout, readable matrices."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from scripts.jsonable import to_jsonable


def print_json(obj: Any) -> None:
    """Write ``obj`` as indented JSON to stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def format_matrix(
    matrix: np.ndarray, row_names: Sequence[str], col_names: Sequence[str], fmt: str = "{:9.4f}"
) -> str:
    """A readable table of ``matrix`` with named rows and columns."""
    width = max(len(fmt.format(0.0)), *(len(c) for c in col_names))
    label = max(len(r) for r in row_names)
    lines = [" " * label + " " + " ".join(c.rjust(width) for c in col_names)]
    for name, row in zip(row_names, np.asarray(matrix), strict=True):
        lines.append(name.ljust(label) + " " + " ".join(fmt.format(v).rjust(width) for v in row))
    return "\n".join(lines)
