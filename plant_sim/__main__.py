"""``python -m plant_sim``: the plant process on its own (endpoints from the config).

Example::

    python -m plant_sim --run-dir runs/manual --set bus.zenoh.listen='["tcp/127.0.0.1:7447"]'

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
    """Parse ``argv``, run the plant node, print its report."""
    parser = argparse.ArgumentParser(prog="python -m plant_sim", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_node_arguments(parser)
    args = parser.parse_args(argv)
    stop = stop_on_signals()
    try:
        cfg, scenario, duration = load_node_arguments(args)
        from plant_sim.node import PlantNode

        node = PlantNode(cfg, scenario, args.run_dir, duration, stop)
    except HilrigError as exc:
        print(f"plant_sim: error: {exc}", file=sys.stderr)
        return 2
    report = node.run(lockstep=args.lockstep)
    print(json.dumps({k: report[k] for k in ("role", "verdict", "reason", "t", "k")}))
    return 1 if report["verdict"] == "error" else 0


if __name__ == "__main__":
    sys.exit(main())
