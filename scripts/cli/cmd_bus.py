"""``rig bus dbc [--output FILE]``: export the message catalog as a DBC file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bus.runtime.arguments import add_config_arguments, load_from_args
from config.errors import ConfigError


def _dbc(args: argparse.Namespace) -> int:
    from bus.catalog import Catalog

    text = Catalog.from_config(load_from_args(args).bus).dbc_string()
    if args.output:
        path = Path(args.output)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        except OSError as exc:
            raise ConfigError(f"--output {path}: cannot be written: {exc.strerror}") from None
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
    add_config_arguments(dbc, json_flag=False)
    dbc.set_defaults(func=_dbc)
