"""``rig telemetry``: the MAVLink 2 telemetry bridge against a running rig.

It joins the rig's bus (``bus.*`` as for the nodes), streams to ``telemetry.gcs`` (default
``udpout:127.0.0.1:14550``, where MAVProxy and QGroundControl listen) and takes set points and
parameters from the ground station until Ctrl-C (or SIGTERM, SIGHUP: exit code 3) or
``--duration`` seconds.  Prints the final report (``--json``: as JSON).
"""

from __future__ import annotations

from pathlib import Path

from bus.runtime.arguments import add_config_arguments, load_from_args, seconds
from config.verdicts import Verdict
from scripts.cli.output import print_json


def register(subparsers) -> None:
    """Add ``rig telemetry``."""
    parser = subparsers.add_parser("telemetry", help="MAVLink 2 bridge to a ground station",
                                   description=__doc__)
    add_config_arguments(parser)
    parser.add_argument("--gcs", default=None, metavar="ADDRESS",
                        help="pymavlink address of the ground station (telemetry.gcs)")
    parser.add_argument("--duration", type=seconds, default=None, metavar="S",
                        help="wall-clock seconds (default: until Ctrl-C)")
    parser.add_argument("--run-dir", default=None, metavar="DIR",
                        help="where the bridge's records go (default <rig.runs_dir>/"
                             "<stamp>-telemetry)")
    parser.set_defaults(func=run)


def run(args) -> int:
    """Run the bridge; print its final report."""
    from bus.runtime.signals import stop_on_signals
    from bus.telemetry.node import TelemetryNode
    from scripts.run_directory import new_run_dir

    if args.gcs:
        args.overrides.append(f"telemetry.gcs={args.gcs}")
    cfg = load_from_args(args)
    run_dir = new_run_dir("telemetry", cfg.rig.runs_dir, args.run_dir)
    report = TelemetryNode(cfg, Path(run_dir), args.duration, stop_on_signals()).run()
    if args.json:
        print_json(report)
    else:
        print(f"telemetry {report['verdict']}: {report['reason']}  (records in {run_dir})\n"
              f"commands {report['commands']}  signing {report['signing']}")
    return command_verdict(report["verdict"]).exit_code


def command_verdict(node_verdict: str) -> Verdict:
    """The command's verdict for the bridge's: a bridge stopped by a signal is the user's
    run of ``rig telemetry`` interrupted (a node stopped by ``rig up`` is not)."""
    verdict = Verdict(node_verdict)
    return Verdict.INTERRUPTED if verdict is Verdict.STOPPED else verdict
