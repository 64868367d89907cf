"""``rig linearize``: A and B at trim (plain, augmented, scaled as in Appendix D)."""

from __future__ import annotations

from bus.runtime.arguments import add_config_arguments, load_from_args
from plant_sim.linearize import AUGMENTED_STATE_NAMES, design_model
from plant_sim.model import INPUT_NAMES, STATE_NAMES
from plant_sim.parameters import parameter_vector
from plant_sim.trim import trim
from scripts.cli.output import format_matrix, print_json


def register(subparsers) -> None:
    """Add the ``linearize`` subcommand."""
    parser = subparsers.add_parser(
        "linearize", help="analytic A, B at trim (Tables 5-6; --augmented --scaled = Appendix D)",
        description="Linearize the nonlinear aircraft at its trim point.",
    )
    add_config_arguments(parser)
    parser.add_argument("--augmented", action="store_true",
                        help="add x6 = int(V - Vref), x7 = int(theta - theta_ref)")
    parser.add_argument("--scaled", action="store_true",
                        help="design units: V, H and x6 divided by 100 (ERRATA 10)")
    parser.set_defaults(func=run)


def run(args) -> int:
    """Print ``{"A", "B", "states", "inputs"}`` as JSON or as tables."""
    cfg = load_from_args(args)
    point = trim(cfg.aircraft, cfg.flight_condition)
    a, b = design_model(point.x, point.u, parameter_vector(cfg.aircraft),
                        augmented=args.augmented, scaled=args.scaled)
    states = list(AUGMENTED_STATE_NAMES if args.augmented else STATE_NAMES)
    if args.json:
        print_json({"A": a, "B": b, "states": states, "inputs": list(INPUT_NAMES),
                    "augmented": args.augmented, "scaled": args.scaled})
        return 0
    units = "design units (V, H, int_V / 100)" if args.scaled else "physical units"
    print(f"A ({units})\n{format_matrix(a, states, states)}\n")
    print(f"B ({units})\n{format_matrix(b, states, list(INPUT_NAMES))}")
    return 0
