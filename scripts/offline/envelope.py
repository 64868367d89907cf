"""The operating envelope (thesis section 3.3.5): sweep, judge each point, find the boundaries.

A point is a scenario built from the base excitation and one or two swept values
(:class:`config.envelope_schema.SweepAxis`), flown with the single-point design (the nominal F
and K about the point's trim) or the gain-scheduled law, judged by the stated criteria
(:class:`config.envelope_schema.EnvelopeCriteria`) from the nonlinear run and the sampled
linear loop.  Points run in parallel (processes) with a progress bar on stderr.  A Ctrl-C
stops the sweep: the points that finished keep their results, the others are ``not_run``.
"""

from __future__ import annotations

import sys
from concurrent.futures import as_completed
from typing import Any

import numpy as np

from bus.runtime.signals import StopSignals
from config.aircraft_schema import FlightCondition
from config.errors import HilrigError
from config.full_config import RigConfig
from config.scenario_catalog import Scenario, load_scenario, plant_config
from flight_computer.analysis import closed_loop_matrix
from flight_computer.factory import build_law
from flight_computer.scheduling import GainSchedule, ScheduledLaw, law_at, with_plant_model
from plant_sim.errors import TrimError
from plant_sim.linearize import analytic_jacobians
from plant_sim.parameters import parameter_vector
from plant_sim.plant_factory import design_trim
from plant_sim.trim import trim
from scripts.offline.parallel import process_pool

#: Classes in the order that names a point (the first that applies).
CLASSES = ("untrimmed", "unstable", "saturated", "oscillatory", "sluggish")
OK = "ok"
#: The class of a point a Ctrl-C kept from running.
NOT_RUN = "not_run"
#: Axes that excite the loop with the base scenario's initial perturbation.
PERTURBED_AXES = ("V", "Xcg", "rho")
UNITS = {"V": "ft/s", "theta_ref": "rad", "dist_V": "ft/s^2", "dist_theta": "rad/s",
         "Xcg": "ft", "rho": "slug/ft^3"}  # fmt: skip


def nominal_value(cfg: RigConfig, axis: str) -> float:
    """The axis's value at the nominal point (no shift, no disturbance, no set-point change)."""
    return {"V": cfg.flight_condition.V, "Xcg": cfg.aircraft.Xcg, "rho": cfg.aircraft.rho}.get(
        axis, 0.0
    )


def axis_values(cfg: RigConfig, axis: str, points: int | None = None) -> list[float]:
    """The swept values of ``axis`` (``points`` overrides the configured count)."""
    spec = cfg.envelope.axes[axis]
    return np.linspace(spec.start, spec.stop, points or spec.points).round(6).tolist()


def point_scenario(cfg: RigConfig, point: dict[str, float]) -> Scenario:
    """The scenario of one envelope point (``{axis: value}``, one or two axes)."""
    base = load_scenario(cfg.envelope.base_scenario)
    label = "-".join(f"{k}={v:g}" for k, v in point.items())
    update: dict[str, Any] = {"name": f"envelope-{label}", "duration_s": cfg.envelope.duration_s}
    if not any(axis in PERTURBED_AXES for axis in point):
        update["initial_offset"] = base.initial_offset.model_copy(update={"V": 0.0, "theta": 0.0})
    overrides = list(base.plant_overrides)
    disturbance = base.disturbance.as_list()
    for axis, value in point.items():
        if axis == "V":
            update["equilibrium"] = FlightCondition(
                V=value, H=cfg.flight_condition.H, theta=cfg.flight_condition.theta
            )
        elif axis == "theta_ref":
            update["setpoint_offset"] = base.setpoint_offset.model_copy(update={"theta": value})
        elif axis == "dist_V":
            disturbance[1] = value
        elif axis == "dist_theta":
            disturbance[2] = value
        else:
            overrides.append(f"aircraft.{axis}={value!r}")
    update["disturbance"] = base.disturbance.model_validate(
        dict(zip(("alpha", "V", "theta", "q", "H"), disturbance, strict=True))
    )
    update["plant_overrides"] = overrides
    return base.model_copy(update=update)


_CACHE: dict[tuple[str, str], Any] = {}


def _shared(cfg: RigConfig, kind: str):
    """Per-process cache of the nominal law or the gain schedule."""
    key = (cfg.model_dump_json(), kind)
    if key not in _CACHE:
        if kind == "single":
            _CACHE[key] = build_law(cfg)
        else:
            grid = cfg.envelope.schedule
            _CACHE[key] = GainSchedule(cfg, grid.airspeeds, grid.known)
    return _CACHE[key]


def make_law(cfg: RigConfig, scenario: Scenario, controller: str):
    """The ``single`` (nominal gains) or ``scheduled`` law about the scenario's trim."""
    reference = design_trim(cfg, scenario)
    carrier = law_at(cfg, reference.x, reference.u, _shared(cfg, "single"))
    if controller == "single":
        return carrier
    physics = plant_config(cfg, scenario).aircraft
    schedule = _shared(cfg, "scheduled")
    known = {name: float(getattr(physics, name)) for name in schedule.known}
    return ScheduledLaw(schedule, carrier, known)


def linear_poles(cfg: RigConfig, scenario: Scenario, law) -> dict[str, float]:
    """Spectral radius and least damping of the sampled loop, the true plant linearized.

    The plant is linearized at its own equilibrium (the shifted aircraft at the operating
    point), or at the controller's trim if it has none within the limits.
    """
    physics = plant_config(cfg, scenario)
    try:
        point = trim(physics.aircraft, physics.flight_condition)
    except HilrigError:
        point = design_trim(cfg, scenario)
    a, b = analytic_jacobians(point.x, point.u, parameter_vector(physics.aircraft))
    carrier = law.carrier if isinstance(law, ScheduledLaw) else law
    if isinstance(law, ScheduledLaw):
        law.schedule_at(point.x[1])
    z = np.linalg.eigvals(closed_loop_matrix(with_plant_model(carrier, a, b)))
    z = z[np.abs(z) > 1e-9]
    s = np.log(z.astype(complex)) / carrier.sample_time_s
    damping = -s.real / np.abs(s)
    oscillatory = np.abs(s.imag) > 1e-6
    return {
        "spectral_radius": float(np.max(np.abs(z))),
        "min_damping": float(np.min(damping[oscillatory])) if oscillatory.any() else 1.0,
    }


def swings(error: np.ndarray, band: float, tail_fraction: float) -> int:
    """Sign changes of ``error`` beyond +-``band`` in the last ``tail_fraction`` of the run."""
    tail = error[int(len(error) * (1.0 - tail_fraction)) :]
    signs = np.sign(tail[np.abs(tail) > band])
    return int(np.count_nonzero(np.diff(signs)))


def classify(cfg: RigConfig, summary, trajectory, linear: dict[str, float]) -> list[str]:
    """The classes (:data:`CLASSES`) that apply to one point; empty means ``ok``."""
    crit, bands = cfg.envelope.criteria, cfg.simulation.response
    flags = []
    if summary.verdict == "diverged" or linear["spectral_radius"] >= 1.0:
        flags.append("unstable")
    if summary.saturation_time_s > crit.max_saturation_s:
        flags.append("saturated")
    errors = trajectory.truth[:, 1:3] - np.array(trajectory.setpoint)
    swinging = max(
        swings(errors[:, 0], bands.settle_band_V_ft_s, crit.tail_fraction),
        swings(errors[:, 1], bands.settle_band_theta_rad, crit.tail_fraction),
    )
    if linear["min_damping"] < crit.min_damping or swinging >= crit.min_swings:
        flags.append("oscillatory")
    if summary.settling_time_s is None or summary.settling_time_s > crit.max_settling_s:
        flags.append("sluggish")
    return [c for c in CLASSES if c in flags]


def evaluate(job: tuple[RigConfig, dict[str, float], str, float | None]) -> dict[str, Any]:
    """Run and judge one point (the worker function): ``(cfg, point, controller, duration)``."""
    from scripts.offline.harness import simulate

    cfg, point, controller, duration = job
    row: dict[str, Any] = {"point": point, "controller": controller}
    try:
        scenario = point_scenario(cfg, point)
        law = make_law(cfg, scenario, controller)
        linear = linear_poles(cfg, scenario, law)
        if isinstance(law, ScheduledLaw):
            law.reset()
        trajectory = simulate(cfg, scenario, duration_s=duration, law=law)
        summary = trajectory.summary(cfg)
    except TrimError as exc:
        return {**row, "class": "untrimmed", "flags": ["untrimmed"], "reason": str(exc)}
    flags = classify(cfg, summary, trajectory, linear)
    return {
        **row, "class": flags[0] if flags else OK, "flags": flags, "reason": summary.reason,
        "settling_time_s": summary.settling_time_s, "saturation_time_s": summary.saturation_time_s,
        "peak_control_deviation": summary.peak_control_deviation, **linear,
    }  # fmt: skip


def run_points(cfg, points, controller, duration=None, workers=None, progress=True) -> list[dict]:
    """Evaluate ``points`` in parallel over ``workers`` processes, tqdm bar on stderr.

    A Ctrl-C (``KeyboardInterrupt``) ends the sweep early: the rows of the points that
    finished are returned, the others have the class :data:`NOT_RUN`
    (:func:`unfinished` counts them).  A signal raises only while points run; the caller
    holds signals around the rest (:func:`scripts.offline.envelope_report.run_envelope`).
    """
    from tqdm import tqdm

    jobs = [(cfg, p, controller, duration) for p in points]
    workers = workers or cfg.envelope.workers
    bar = tqdm(total=len(jobs), desc=f"envelope ({controller})", file=sys.stderr,
               disable=not progress, leave=False)  # fmt: skip
    results: list[dict | None] = [None] * len(jobs)
    futures: dict = {}
    try:
        with StopSignals(raising=True) as stops:  # a signal ends the points, not what follows
            stops.check()  # one the caller already holds
            if workers == 1:
                for i, job in enumerate(jobs):
                    results[i] = evaluate(job)
                    bar.update()
            else:
                with process_pool(workers, ignore_interrupt=True) as pool:
                    futures = {pool.submit(evaluate, job): i for i, job in enumerate(jobs)}
                    try:
                        for future in as_completed(futures):
                            results[futures[future]] = future.result()
                            bar.update()
                    except KeyboardInterrupt:  # the running points finish, the queued not
                        pool.shutdown(wait=False, cancel_futures=True)
    except KeyboardInterrupt:
        pass
    for future, i in futures.items():  # points that finished while the pool wound down
        if results[i] is None and future.done() and not future.cancelled():
            if future.exception() is None:
                results[i] = future.result()
    bar.close()
    return [r if r is not None else {"point": p, "controller": controller, "class": NOT_RUN,
                                     "flags": [], "reason": "interrupted before this point ran"}
            for p, r in zip(points, results, strict=True)]  # fmt: skip


def unfinished(result: dict[str, Any]) -> int:
    """Points of a :func:`sweep` or :func:`grid` result that did not run (interrupted)."""
    rows = result["rows"] if "rows" in result else [r for d in result.values() for r in d["rows"]]
    return sum(r["class"] == NOT_RUN for r in rows)


def boundaries(cfg: RigConfig, axis: str, rows: list[dict]) -> dict[str, Any]:
    """The acceptable interval around the nominal value of a 1-D sweep, and what ends it."""
    values = [r["point"][axis] for r in rows]
    nominal = nominal_value(cfg, axis)
    centre = int(np.argmin(np.abs(np.array(values) - nominal)))
    if rows[centre]["class"] == NOT_RUN:
        return {"low": None, "high": None, "low_limit": None, "high_limit": None,
                "note": "the nominal point did not run (interrupted)"}  # fmt: skip
    if rows[centre]["class"] != OK:
        return {
            "low": None,
            "high": None,
            "low_limit": None,
            "high_limit": None,
            "note": f"not acceptable at {values[centre]:g}: {rows[centre]['class']}",
        }
    low = high = centre
    while low > 0 and rows[low - 1]["class"] == OK:
        low -= 1
    while high < len(rows) - 1 and rows[high + 1]["class"] == OK:
        high += 1

    def limit(i):
        return None if i < 0 or i >= len(rows) else "+".join(rows[i]["flags"]) or rows[i]["class"]

    return {"low": values[low], "high": values[high], "low_limit": limit(low - 1),
            "high_limit": limit(high + 1)}  # fmt: skip


def sweep(cfg: RigConfig, axes, controller: str, points=None, duration=None, workers=None,
          progress=True) -> dict[str, Any]:  # fmt: skip
    """One-at-a-time sweep of ``axes``: ``{axis: {"rows": [...], "boundary": {...}}}``."""
    jobs = [(axis, {axis: v}) for axis in axes for v in axis_values(cfg, axis, points)]
    rows = run_points(cfg, [p for _, p in jobs], controller, duration, workers, progress)
    result: dict[str, Any] = {}
    for axis in axes:
        mine = [r for (a, _), r in zip(jobs, rows, strict=True) if a == axis]
        result[axis] = {"rows": mine, "boundary": boundaries(cfg, axis, mine)}
    return result


def grid(cfg: RigConfig, axes: tuple[str, str], controller: str, points=None, duration=None,
         workers=None, progress=True) -> dict[str, Any]:  # fmt: skip
    """A 2-D grid of two axes: values and the class of each point (row-major in axes[0])."""
    n = points or cfg.envelope.grid_points
    first, second = (axis_values(cfg, a, n) for a in axes)
    pts = [{axes[0]: a, axes[1]: b} for a in first for b in second]
    rows = run_points(cfg, pts, controller, duration, workers, progress)
    return {"axes": list(axes), "values": [first, second], "rows": rows}
