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

import argparse
import json
import sys

from bus.clock import stop_on_signals
from config.errors import HilrigError
from config.rig_schema import add_node_arguments, load_node_arguments


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv``, run the flight-computer node, print its report."""
    parser = argparse.ArgumentParser(prog="python -m flight_computer", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_node_arguments(parser)
    parser.add_argument("--design", metavar="FILE", default=None,
                        help="the stored controller design (`rig design --save FILE`); "
                             "required: this node does not design")
    args = parser.parse_args(argv)
    if args.design is None:
        from flight_computer.node import DESIGN_HINT

        print(f"flight_computer: error: no controller design (--design FILE): this node "
              f"does not design (it never imports the plant model); {DESIGN_HINT}",
              file=sys.stderr)
        return 2
    stop = stop_on_signals()
    try:
        cfg, scenario, duration = load_node_arguments(args)
        from flight_computer.node import FlightComputerNode

        node = FlightComputerNode(cfg, scenario, args.run_dir, duration, stop,
                                  design=args.design)
    except HilrigError as exc:
        print(f"flight_computer: error: {exc}", file=sys.stderr)
        return 2
    report = node.run(lockstep=args.lockstep)
    print(json.dumps({k: report[k] for k in ("role", "verdict", "reason", "t", "k")}))
    return 1 if report["verdict"] == "error" else 0


if __name__ == "__main__":
    sys.exit(main())
