"""``rig trim``: the equilibrium (state, controls, residual) at the configured flight condition."""

from __future__ import annotations

from bus.runtime.arguments import add_config_arguments, load_from_args
from plant_sim.model import INPUT_NAMES, INPUT_UNITS, STATE_NAMES, STATE_UNITS
from plant_sim.trim import trim
from scripts.cli.output import print_json


def register(subparsers) -> None:
    """Add the ``trim`` subcommand."""
    parser = subparsers.add_parser(
        "trim",
        help="equilibrium at the flight condition (eqs. 2.11-2.15 or numerical)",
        description="Trim the aircraft in level flight at flight_condition.{V,H,theta}.",
    )
    add_config_arguments(parser)
    parser.add_argument(
        "--method",
        choices=("numerical", "closed_form"),
        default="numerical",
        help="numerical (scipy root, any condition) or the thesis's closed form",
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    """Print the trim point as JSON or as a table."""
    cfg = load_from_args(args)
    point = trim(cfg.aircraft, cfg.flight_condition, args.method)
    if args.json:
        print_json(point.as_dict())
        return 0
    print(
        f"trim ({point.method}) at V={cfg.flight_condition.V} ft/s, H={cfg.flight_condition.H} ft,"
        f" theta={cfg.flight_condition.theta} rad"
    )
    for name, unit, value in zip(STATE_NAMES, STATE_UNITS, point.x, strict=True):
        print(f"  state    {name:<9} {value:12.6f} {unit}")
    for name, unit, value in zip(INPUT_NAMES, INPUT_UNITS, point.u, strict=True):
        print(f"  control  {name:<9} {value:12.6f} {unit}")
    print(f"  residual ||f(x,u)|| = {point.residual:.3e}")
    return 0
