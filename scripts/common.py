"""Shared pieces of the ``rig`` subcommands: config arguments, JSON output, tables."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from config import load_config
from config.rig_config import RigConfig


def add_config_arguments(parser: argparse.ArgumentParser, json_flag: bool = True) -> None:
    """Add ``--config DIR``, repeatable ``--set key=value`` and (optionally) ``--json``."""
    parser.add_argument("--config", metavar="DIR", default=None,
                        help="config directory (default: the package's config/)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="override a setting with a dotted key, e.g. aircraft.Xcg=0.15 "
                             "(repeatable)")
    if json_flag:
        parser.add_argument("--json", action="store_true",
                            help="print machine-readable JSON on stdout (and nothing else)")


def load_from_args(args: argparse.Namespace) -> RigConfig:
    """The validated config named by ``--config`` and ``--set``."""
    return load_config(args.config, args.overrides)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays/scalars (and nested containers) into plain JSON types."""
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    return obj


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
