"""``rig bus dbc [--output FILE]``: export the message catalog as a DBC file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from config.errors import ConfigError


def _bus_config(args: argparse.Namespace):
    """The ``bus`` section from the rig config loader if present, else ``config/bus.yaml``."""
    from config.bus_schema import BusConfig

    try:  # the rig-wide loader (another module) composes every section
        from config.loader import load_config  # type: ignore[import-not-found]
    except ImportError:
        load_config = None
    if load_config is not None:
        return load_config(args.config, overrides=args.set).bus
    import yaml

    path = Path(args.config) / "bus.yaml"
    if not path.exists():
        return BusConfig()
    with path.open() as handle:
        section = (yaml.safe_load(handle) or {}).get("bus", {})
    try:
        return BusConfig.model_validate(section)
    except ValueError as exc:
        raise ConfigError(f"{path}: bus: {exc}") from exc


def _dbc(args: argparse.Namespace) -> int:
    from bus.catalog import Catalog

    text = Catalog.from_config(_bus_config(args)).dbc_string()
    if args.output:
        path = Path(args.output)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(path)
    else:
        sys.stdout.write(text)
    return 0


def register(subparsers) -> None:
    """Add ``rig bus`` and its ``dbc`` subcommand."""
    parser = subparsers.add_parser("bus", help="the message catalog and the bus")
    parser.set_defaults(func=lambda _args: parser.print_help() or 2)
    commands = parser.add_subparsers(dest="bus_command", metavar="BUS_COMMAND")
    dbc = commands.add_parser("dbc", help="write the catalog as a DBC file")
    dbc.add_argument("--output", "-o", help="file to write (default: stdout)")
    dbc.add_argument("--config", default="config", help="config directory (default: config/)")
    dbc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a config key (dotted, repeatable)")
    dbc.set_defaults(func=_dbc)
