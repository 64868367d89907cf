"""Gain scheduling (the thesis's chapter 5 proposal): designs on a grid, interpolated in flight.

The configured design (LQR F, observer K and its sampled update) is made at every point of a
grid of flight conditions - airspeeds, and optionally model parameters that the flight computer
is told (``Xcg``, ``rho``: "known" parameters, e.g. from a loading sheet or an air-data
computer).  In flight the gains are interpolated (multilinear, clipped to the grid) at the
*measured* airspeed and the known parameter values, and applied about the operating point's
trim, which the law shares with the D/A calibration.  The integrators and observer state are
one set, carried across gain changes.

Every gain set is a :class:`~flight_computer.law.ControlLaw` built by the normal factory; the
scheduled law runs the normal law's step with the interpolated matrices loaded
(:meth:`ControlLaw.gains` / :meth:`ControlLaw.set_gains`), so there is one implementation of
the step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from config.full_config import RigConfig
from flight_computer.errors import DesignError
from flight_computer.factory import build_law
from flight_computer.law import ControlLaw
from flight_computer.signals import Command, Measurement, Setpoint


def _gains(law: ControlLaw) -> list[np.ndarray]:
    return list(law.gains().values())


def _load_gains(law: ControlLaw, flat: np.ndarray, shapes: Sequence[tuple[int, ...]]) -> None:
    names = list(law.gains())
    cursor = 0
    unpacked = {}
    for name, shape in zip(names, shapes, strict=True):
        size = int(np.prod(shape))
        unpacked[name] = flat[cursor : cursor + size].reshape(shape)
        cursor += size
    law.set_gains(unpacked)


def law_at(cfg: RigConfig, trim_x, trim_u, base: ControlLaw | None = None) -> ControlLaw:
    """A law with the gains of ``base`` (default: designed from ``cfg``) about another trim.

    The single-point controller flown at an operating point other than its design point: the
    same F and K, the operating point's trim for the deviations and the D/A calibration.
    """
    base = base if base is not None else build_law(cfg)
    design = dataclasses.replace(
        base.design, trim_x=np.asarray(trim_x, dtype=float), trim_u=np.asarray(trim_u, dtype=float)
    )
    return ControlLaw(design, base.settings)


def with_plant_model(law: ControlLaw, a_plant, b_plant) -> ControlLaw:
    """A copy of ``law`` whose design carries another physical (A, B), for linear analysis."""
    copy = ControlLaw(
        dataclasses.replace(law.design, A_plant=np.asarray(a_plant), B_plant=np.asarray(b_plant)),
        law.settings,
    )
    _load_gains(
        copy, np.concatenate([g.ravel() for g in _gains(law)]), [g.shape for g in _gains(law)]
    )
    return copy


class GainSchedule:
    """Gain sets designed on a grid of airspeeds (and known parameters), interpolated.

    Parameters
    ----------
    cfg : RigConfig
        Design settings; the grid replaces ``flight_condition.V`` (H and theta kept) and the
        named aircraft parameters.
    airspeeds : sequence of float
        Design airspeeds [ft/s], increasing.
    known : mapping of str to sequence of float, optional
        Aircraft parameter name -> increasing grid values (e.g. ``{"Xcg": [-1, 0, 0.2]}``).

    Raises
    ------
    DesignError
        A grid point cannot be trimmed or designed (its message names the point).
    """

    def __init__(
        self,
        cfg: RigConfig,
        airspeeds: Sequence[float],
        known: Mapping[str, Sequence[float]] | None = None,
    ) -> None:
        self.known = {name: [float(v) for v in values] for name, values in (known or {}).items()}
        self.axes = [np.asarray(airspeeds, dtype=float)] + [
            np.asarray(v) for v in self.known.values()
        ]
        for axis in self.axes:
            if axis.size < 2 or np.any(np.diff(axis) <= 0):
                raise DesignError(f"gain schedule: grid {axis.tolist()} must increase, >= 2 points")
        grids = np.meshgrid(*self.axes, indexing="ij")
        values = None
        for index in np.ndindex(*grids[0].shape):
            point = [float(g[index]) for g in grids]
            law = build_law(self._point_config(cfg, point))
            flat = np.concatenate([g.ravel() for g in _gains(law)])
            if values is None:
                values = np.empty((*grids[0].shape, flat.size))
                self.shapes = [g.shape for g in _gains(law)]
            values[index] = flat
        self._interp = RegularGridInterpolator(self.axes, values)
        self._low = np.array([a[0] for a in self.axes])
        self._high = np.array([a[-1] for a in self.axes])

    def _point_config(self, cfg: RigConfig, point: list[float]) -> RigConfig:
        condition = cfg.flight_condition.model_copy(update={"V": point[0]})
        aircraft = cfg.aircraft.model_copy(update=dict(zip(self.known, point[1:], strict=True)))
        try:
            return cfg.model_copy(update={"flight_condition": condition, "aircraft": aircraft})
        except Exception as exc:  # noqa: BLE001 - report the point
            raise DesignError(f"gain schedule: bad grid point {point}: {exc}") from None

    def gains(self, airspeed: float, known_values: Sequence[float] = ()) -> np.ndarray:
        """The flattened, interpolated gain set at ``airspeed`` and the known values."""
        query = np.clip(np.array([airspeed, *known_values], dtype=float), self._low, self._high)
        return self._interp(query[np.newaxis, :])[0]


class ScheduledLaw:
    """The sampled law with gains interpolated on the measured airspeed (same interface).

    Parameters
    ----------
    schedule : GainSchedule
    carrier : ControlLaw
        The law about the operating point's trim (:func:`law_at`); its gains are replaced at
        every step.
    known_values : mapping of str to float, optional
        The values of the schedule's known parameters (what the flight computer is told).
    """

    def __init__(
        self,
        schedule: GainSchedule,
        carrier: ControlLaw,
        known_values: Mapping[str, float] | None = None,
    ) -> None:
        self.schedule = schedule
        self.carrier = carrier
        values = known_values or {}
        missing = [name for name in schedule.known if name not in values]
        if missing:
            raise DesignError(f"scheduled law: known parameter value(s) {missing} not given")
        self.known_values = [float(values[name]) for name in schedule.known]
        self.sample_time_s = carrier.sample_time_s
        self.computation_delay_s = carrier.computation_delay_s
        self.settings = carrier.settings
        self.design = carrier.design

    def reset(self, measurement: Measurement | None = None) -> None:
        """Reset the carrier's state (gains at the measured or trim airspeed)."""
        airspeed = self.carrier.scaling.trim_x[1] if measurement is None else measurement.V
        self.schedule_at(airspeed)
        self.carrier.reset(measurement)

    def schedule_at(self, airspeed: float) -> None:
        """Load the gains interpolated at ``airspeed`` [ft/s] into the carrier."""
        _load_gains(
            self.carrier, self.schedule.gains(airspeed, self.known_values), self.schedule.shapes
        )

    def step(self, measurement: Measurement, setpoint: Setpoint | None = None) -> Command:
        """Schedule on ``measurement.V``, then one step of the law."""
        self.schedule_at(measurement.V)
        return self.carrier.step(measurement, setpoint)

    def linear_model(self):
        """The carrier's linear model at the gains last loaded."""
        return self.carrier.linear_model()
