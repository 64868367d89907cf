"""``python -m flight_computer``: the flight-computer process on its own (endpoints from config).

The node runs a stored controller design and never designs (it does not import the plant
model): make the design first with the same config, ``--set`` overrides and scenario.

Example::

    rig design --save design.json
    python -m flight_computer --run-dir runs/manual --design design.json \
        --set bus.zenoh.connect='["tcp/127.0.0.1:7447"]'

(``rig up`` does both itself: it writes ``design.json`` into the run directory.)

Prints the final report as one JSON line on stdout; exit code 0 unless the run ended in
``error``.
"""

from __future__ import annotations

import sys

from bus.runtime.node_base import node_main
from config.errors import ConfigError


def _design_argument(parser) -> None:
    parser.add_argument("--design", metavar="FILE", default=None,
                        help="the stored controller design (`rig design --save FILE`); "
                             "required: this node does not design")
    parser.add_argument("--rejoin", action="store_true",
                        help="the plant is already running (a restarted flight computer): "
                             "initialize the observer from the first measurements")


def _flight_computer_node(args, cfg, scenario, duration_s, stop):
    from flight_computer.design_store import DESIGN_HINT
    from flight_computer.node import FlightComputerNode

    if args.design is None:
        raise ConfigError("no controller design (--design FILE): this node does not design "
                          f"(it never imports the plant model); {DESIGN_HINT}")
    return FlightComputerNode(cfg, scenario, args.run_dir, duration_s, stop, design=args.design,
                              rejoin=args.rejoin)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv``, run the flight-computer node, print its report."""
    return node_main("flight_computer", __doc__, _flight_computer_node, argv, _design_argument)


if __name__ == "__main__":
    sys.exit(main())
