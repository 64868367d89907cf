"""Command-line arguments of every process: ``--config/--set``, node options, checked numbers.

One home for the argument helpers of the ``rig`` subcommands and of the node processes
(``python -m plant_sim``, ``python -m flight_computer``, ``python -m bus.telemetry``); the
``--set`` text itself is parsed by the loader (:func:`config.loader.load_config`) only.

``type=number(float, gt=0)`` makes ``argparse`` refuse ``--duration 0``, ``--duration -1``,
``--duration nan`` and ``--duration inf`` with one line naming the option and the allowed range
(``argument --duration: must be a finite number > 0, got '0'``, exit code 2), before anything
runs.  Every numeric option of the project uses this one helper.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from config.loader import load_config
from config.rig_schema import DEFAULT_SCENARIO

if TYPE_CHECKING:
    from config.full_config import RigConfig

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


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by ``python -m plant_sim`` and ``python -m flight_computer``."""
    add_config_arguments(parser, json_flag=False)
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help=f"scenario of the catalog (default {DEFAULT_SCENARIO})")
    parser.add_argument("--run-dir", required=True, help="directory of the run's records")
    parser.add_argument("--duration", type=seconds, default=None,
                        help="simulated seconds (default rig.duration_s)")
    parser.add_argument("--lockstep", action="store_true",
                        help="lockstep over the bus instead of the wall clock")


def load_node_arguments(args: argparse.Namespace):
    """``(cfg, scenario, duration_s)`` from the parsed node arguments."""
    from config.scenario_catalog import load_scenario

    cfg = load_from_args(args)
    scenario = load_scenario(args.scenario, args.config)
    duration = args.duration if args.duration is not None else cfg.rig.duration_s
    return cfg, scenario, duration
