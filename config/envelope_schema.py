"""Typed ``envelope:`` section: the operating-envelope sweep (thesis section 3.3.5) and schedule."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from config.strict_model import StrictModel

AxisName = Literal["V", "theta_ref", "dist_V", "dist_theta", "Xcg", "rho"]


class SweepAxis(StrictModel):
    """One swept quantity: ``points`` values evenly from ``start`` to ``stop``.

    Axes: ``V`` operating airspeed [ft/s] (equilibrium, with the base perturbation);
    ``theta_ref`` pitch set-point change [rad]; ``dist_V`` constant V-dot disturbance
    [ft/s^2]; ``dist_theta`` constant theta-dot disturbance [rad/s]; ``Xcg`` [ft] and ``rho``
    [slug/ft^3] plant-only shifts (with the base perturbation).
    """

    start: float
    stop: float
    points: Annotated[int, Field(ge=2, le=200)] = 9

    @model_validator(mode="after")
    def _ordered(self) -> SweepAxis:
        if not self.start < self.stop:
            raise ValueError(f"start ({self.start}) must be < stop ({self.stop})")
        return self


class EnvelopeCriteria(StrictModel):
    """How a point is judged (any that applies is listed; the first in this order names it).

    unstable: the run diverged, or the sampled linear loop has spectral radius >= 1.
    saturated ("controls out of bounds"): some control saturated longer than ``max_saturation_s``.
    oscillatory: the dominant closed-loop pole's damping ratio is below ``min_damping``, or the
    tracked errors still swing: ``min_swings`` sign changes larger than the settle band in the
    last ``tail_fraction`` of the run.
    untrimmed: the operating point has no equilibrium within the controls' limits.
    sluggish: not settled (``simulation.response`` bands) within ``max_settling_s``.
    """

    max_saturation_s: Annotated[float, Field(ge=0)] = 1.0
    min_damping: Annotated[float, Field(ge=0, le=1)] = 0.1
    min_swings: Annotated[int, Field(ge=1)] = 3
    tail_fraction: Annotated[float, Field(gt=0, le=1)] = 0.4
    max_settling_s: Annotated[float, Field(gt=0)] = 10.0


class ScheduleGrid(StrictModel):
    """Gain-schedule design grid: airspeeds [ft/s] and optional known parameters' grids."""

    airspeeds: list[float] = [150.0, 170.0, 190.66, 210.0, 230.0, 250.0]
    known: dict[str, list[float]] = {}


class EnvelopeConfig(StrictModel):
    """``rig envelope``: axes, base excitation, duration, criteria, grid and schedule."""

    duration_s: Annotated[float, Field(gt=0, le=600)] = 15.0
    base_scenario: str = "perturbation"
    axes: dict[AxisName, SweepAxis] = {
        "V": SweepAxis(start=140.0, stop=270.0, points=14),
        "theta_ref": SweepAxis(start=-0.35, stop=0.2, points=12),
        "dist_V": SweepAxis(start=0.0, stop=30.0, points=11),
        "dist_theta": SweepAxis(start=0.0, stop=0.5, points=11),
        "Xcg": SweepAxis(start=-3.4, stop=0.6, points=21),
        "rho": SweepAxis(start=0.002, stop=0.012, points=11),
    }
    grid_points: Annotated[int, Field(ge=2, le=50)] = 7
    criteria: EnvelopeCriteria = EnvelopeCriteria()
    schedule: ScheduleGrid = ScheduleGrid()
    workers: Annotated[int, Field(ge=1, le=64)] = 2
