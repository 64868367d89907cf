"""``python -m bus.telemetry``: the MAVLink 2 telemetry bridge on its own.

Example::

    python -m bus.telemetry --run-dir runs/manual --set telemetry.gcs=udpout:127.0.0.1:14550

Runs until SIGINT/SIGTERM (or ``--duration`` wall-clock seconds); prints the final report as
one JSON line on stdout.
"""

from __future__ import annotations

import sys

from bus.runtime.node_base import node_main


def _telemetry_node(args, cfg, _scenario, duration_s, stop):
    from bus.telemetry.node import TelemetryNode

    return TelemetryNode(cfg, args.run_dir, duration_s, stop)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv``, run the bridge, print its report."""
    return node_main("bus.telemetry", __doc__, _telemetry_node, argv)


if __name__ == "__main__":
    sys.exit(main())
