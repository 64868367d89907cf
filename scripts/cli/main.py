"""The ``rig`` console script: one command, one subcommand per ``scripts/cli/cmd_*.py`` module.

Each ``cmd_*`` module exposes ``register(subparsers)``, which adds its subparser(s) and sets
``func`` (a callable taking the parsed ``argparse.Namespace`` and returning an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import scripts.cli
from config.errors import HilrigError


def build_parser() -> argparse.ArgumentParser:
    """Collect every ``scripts.cli.cmd_*`` module's subcommands into one parser."""
    parser = argparse.ArgumentParser(
        prog="rig", description="hilrig: hardware-in-the-loop aircraft rig (Jackson 1977)."
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_info in sorted(pkgutil.iter_modules(scripts.cli.__path__), key=lambda m: m.name):
        if module_info.name.startswith("cmd_"):
            importlib.import_module(f"scripts.cli.{module_info.name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; a :class:`HilrigError` becomes exit code 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except HilrigError as exc:
        print(f"rig {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
