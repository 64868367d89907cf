"""``rig design``: the LQR gain F, closed-loop poles and the reduced-order observer.

``--save FILE`` also writes the design as a JSON document
(:func:`flight_computer.design_store.design_document`: the matrices, the law settings and sample
time it is for, and the config sections it was made from).  The flight-computer process runs
it with ``python -m flight_computer --design FILE``: that process never designs, so it never
imports the plant model.  Use the same ``--config``, ``--set`` and ``--scenario`` as the run.
"""

from __future__ import annotations

import sys

import numpy as np

from bus.runtime.arguments import add_config_arguments, load_from_args, number
from flight_computer.design_result import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES
from flight_computer.design_store import save_design
from flight_computer.lqr_design import design_controller
from scripts.cli.output import format_matrix, print_json


def register(subparsers) -> None:
    """Add the ``design`` subcommand."""
    parser = subparsers.add_parser(
        "design", help="LQR gain F (Appendix D's FR), closed-loop poles, observer K and G1-G3",
        description="Design the flight computer's controller and observer (controller.*).",
    )
    add_config_arguments(parser)
    parser.add_argument("--sample-time", type=number(float, gt=0, le=1.0), default=None,
                        metavar="T",
                        help="T [s] for controller.design=discrete "
                             "(default controller.law.sample_time_s)")
    parser.add_argument("--scenario", default=None, metavar="NAME",
                        help="design for this scenario's flight-computer config (its "
                             "overrides and operating point; default: the config as given)")
    parser.add_argument("--save", metavar="FILE", default=None,
                        help="also write the design as JSON for `python -m flight_computer "
                             "--design FILE` (the node runs it without the plant model)")
    parser.set_defaults(func=run)


def design_config(cfg, scenario=None, sample_time_s: float | None = None):
    """The flight computer's config a design is made from: the scenario's controller view
    (:func:`config.scenario_catalog.controller_config`), with the law's T replaced if given (and
    validated like any config: tau < T, T a whole multiple of the plant step)."""
    from config.loader import with_setting
    from config.scenario_catalog import controller_config

    ctrl = controller_config(cfg, scenario) if scenario is not None else cfg
    if sample_time_s is None:
        return ctrl
    return with_setting(ctrl, "controller.law.sample_time_s", float(sample_time_s),
                        f"--sample-time {sample_time_s}")


def _pairs(values: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, dtype=complex)]


def design_summary(design) -> dict:
    """The ``rig design --json`` layout (a stable contract: add fields, never rename)."""
    obs = design.observer
    return {
        "F": design.F,
        "closed_loop_poles": _pairs(design.closed_loop_poles),
        "observer": {
            "K": obs.K, "poles": _pairs(obs.poles), "G1": obs.G1, "G2": obs.G2, "G3": obs.G3,
            "T": obs.T, "discrete": obs.discrete,
        },
        "mode": design.mode,
        "sample_time_s": design.sample_time_s,
        "poles_domain": "z" if design.mode == "discrete" else "s",
        "states": list(STATE_NAMES),
        "inputs": list(INPUT_NAMES),
        "observer_outputs": list(OUTPUT_NAMES),
        "trim": {"x": design.trim_x, "u": design.trim_u},
        "A_s": design.A_s,
        "B_s": design.B_s,
    }  # fmt: skip


def run(args) -> int:
    """Print the design as JSON or as tables."""
    cfg = load_from_args(args)
    scenario = None
    if args.scenario is not None:
        from config.scenario_catalog import load_scenario

        scenario = load_scenario(args.scenario, args.config)
    cfg = design_config(cfg, scenario, args.sample_time)
    design = design_controller(cfg)
    if args.save is not None:
        save_design(args.save, cfg, design, args.scenario)
        print(f"rig design: saved to {args.save} (run it with python -m flight_computer "
              f"--design {args.save})", file=sys.stderr)
    if args.json:
        print_json(design_summary(design))
        return 0
    obs = design.observer
    where = f" at T = {design.sample_time_s} s" if design.sample_time_s else ""
    print(f"{design.mode} design{where}; u = F x (scaled units, deviations from trim)\n")
    print("F (Appendix D's FR)\n" + format_matrix(design.F, INPUT_NAMES, STATE_NAMES) + "\n")
    print("closed-loop poles (" + ("z" if design.sample_time_s else "1/s") + ")")
    for pole in design.closed_loop_poles:
        print(f"  {pole.real:9.4f} {pole.imag:+9.4f}j")
    print(f"\nobserver K ({cfg.controller.observer.gain})")
    print(format_matrix(obs.K, ("alpha", "q"), OUTPUT_NAMES))
    print("\nG1 = A22 - K A12\n" + format_matrix(obs.G1, ("alpha", "q"), ("alpha", "q")))
    print("G2 = A21 - K A11 + G1 K\n" + format_matrix(obs.G2, ("alpha", "q"), OUTPUT_NAMES))
    print("G3 = B2 - K B1\n" + format_matrix(obs.G3, ("alpha", "q"), INPUT_NAMES))
    print("observer poles eig(G1)")
    for pole in obs.poles:
        print(f"  {pole.real:9.4f} {pole.imag:+9.4f}j")
    return 0
