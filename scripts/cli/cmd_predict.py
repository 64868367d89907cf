"""``rig predict``: spectral radius against sample time and the predicted critical T."""

from __future__ import annotations

from bus.runtime.arguments import add_config_arguments, load_from_args
from flight_computer.analysis import predict_critical_T
from scripts.cli.output import print_json


def register(subparsers) -> None:
    """Add the ``predict`` subcommand."""
    parser = subparsers.add_parser(
        "predict", help="rho(T) of the sampled linear loop and the predicted critical T",
        description="Scan the exact discrete closed loop (linear plant, ZOH, delay, the law's "
                    "own discretization) over T and bisect the first rho = 1 crossing. "
                    "Range from controller.analysis.{T_min,T_max,points}.",
    )
    add_config_arguments(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    """Print ``{"critical_T", "curve", "configuration", ...}`` as JSON or as a summary."""
    cfg = load_from_args(args)
    result = predict_critical_T(cfg)
    if args.json:
        print_json(result)
        return 0
    conf = result["configuration"]
    print("configuration: " + ", ".join(
        f"{k}={v}" for k, v in conf.items() if k != "flight_condition"))
    step = max(1, len(result["curve"]) // 15)
    print("\n      T [s]      rho")
    for t, rho in result["curve"][::step]:
        print(f"  {t:9.4f} {rho:9.5f}{'  unstable' if rho >= 1 else ''}")
    critical = result["critical_T"]
    if critical is None:
        where = "below T_min" if result["unstable_from_T_min"] else f"up to T_max={conf['T_max']} s"
        print(f"\ncritical T: none (no crossing {where})")
    else:
        cross = result["crossing"]
        print(f"\ncritical T = {critical:.4f} s; unstable eigenvalue "
              f"{cross['eigenvalue'][0]:.4f}{cross['eigenvalue'][1]:+.4f}j, angle "
              f"{cross['angle_rad']:.3f} rad = {cross['frequency_hz']:.3f} Hz")
    return 0
