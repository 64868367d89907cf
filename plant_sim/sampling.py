"""The plant's half of a sample: controls in, advance, divergence (sensors: :meth:`Plant.sensors`).

The in-process harness, the two-process lockstep and the real-time node all drive the
aircraft through these functions; leaving the divergence bounds or the model's domain is one
exception, :class:`~plant_sim.errors.Diverged`, stamped with the plant's time where it was
found (the run's reason is its :meth:`~config.errors.Diverged.message`: no caller works the
time out).  ``truth.csv``'s columns of every run are
:data:`TRUTH_COLUMNS`, a row :func:`truth_row`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from plant_sim.errors import Diverged, ModelDomainError
from plant_sim.model import STATE_NAMES
from plant_sim.plant import DivergenceBounds, Plant, divergence

TRUTH_COLUMNS = ("t", *STATE_NAMES, "elevator_dev", "flap_dev", "throttle")
"""``truth.csv``'s columns of every run (the plant node adds its step and timing columns)."""


def apply_controls(plant: Plant, controls: Mapping[str, float]) -> None:
    """Hold the ``controls`` frame's signals (``elevator_rad``, ``flap_rad`` deviations from
    trim, ``throttle`` absolute) from now on."""
    plant.apply(controls["elevator_rad"], controls["flap_rad"], controls["throttle"])


def check_bounds(plant: Plant, bounds: DivergenceBounds) -> None:
    """Raise :class:`Diverged` if the state is outside ``simulation.divergence``."""
    reason = divergence(plant.x, bounds)
    if reason:
        raise Diverged(reason, plant.time_s)


def step(plant: Plant) -> None:
    """One integration step of h (the real-time tick); :class:`Diverged` off the domain."""
    try:
        plant.step()
    except ModelDomainError as exc:
        raise Diverged(str(exc), plant.time_s, domain=True) from None


def run_sample(plant: Plant, controls: Mapping[str, float], period_s: float, delay_s: float,
               bounds: DivergenceBounds) -> None:
    """One lockstep sample (:meth:`Plant.run_sample`), then the divergence check.

    Raises
    ------
    Diverged
        Off the model's domain during the sample, or outside ``bounds`` at its end.
    """
    try:
        plant.run_sample(controls, period_s, delay_s)
    except ModelDomainError as exc:
        raise Diverged(str(exc), plant.time_s, domain=True) from None
    check_bounds(plant, bounds)


def truth_row(t: float, x: Sequence[float], deviation: Sequence[float]) -> list:
    """One ``truth.csv`` row (:data:`TRUTH_COLUMNS`): time, state, then the held elevator and
    flap deviations from trim and the throttle."""
    return [t, *x, *deviation]
