"""A stateful aircraft for the harnesses and the plant node: state, held controls, time.

The node and every harness drive the aircraft through this one class, so the physics of a run
differs between them only by when controls arrive, never by a second copy of the model.
Controls arrive as the bus's ``controls`` frame: elevator and flap as deviations from trim
[rad], throttle absolute [0..1].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from config.aircraft_schema import DivergenceLimits
from plant_sim.integrator import advance, rk4_steps
from plant_sim.model import STATE_NAMES, in_domain

#: Names of the state entries as the bus's sensor frames name them.
SENSOR_SIGNALS = {
    "alpha": "alpha_rad", "V": "airspeed_ft_s", "theta": "pitch_rad",
    "q": "pitch_rate_rad_s", "H": "altitude_ft",
}  # fmt: skip
_LIMIT_FIELDS = {
    "alpha": "alpha_rad",
    "V": "V_ft_s",
    "theta": "theta_rad",
    "q": "q_rad_s",
    "H": "H_ft",
}


@dataclass
class Plant:
    """The aircraft integrated with fixed-step RK4, controls held between updates (ZOH).

    Parameters
    ----------
    params : ndarray
        Parameter vector (:func:`plant_sim.parameters.parameter_vector`).
    x : ndarray, shape (5,)
        Initial state ``[alpha, V, theta, q, H]``.
    trim_u : ndarray, shape (3,)
        Absolute trim controls; commands are deviations from it (throttle excepted).
    step_s : float
        Nominal RK4 step h [s].
    disturbance : ndarray, shape (5,), optional
        Constant disturbance added to ``xdot``.
    """

    params: np.ndarray
    x: np.ndarray
    trim_u: np.ndarray
    step_s: float = 1e-3
    disturbance: np.ndarray | None = None
    time_s: float = 0.0
    u: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.params = np.ascontiguousarray(self.params, dtype=float)
        self.x = np.array(self.x, dtype=float)
        self.trim_u = np.array(self.trim_u, dtype=float)
        self.u = self.trim_u.copy()
        self.disturbance = (
            np.zeros(5) if self.disturbance is None else np.array(self.disturbance, dtype=float)
        )

    def apply(self, elevator_rad: float, flap_rad: float, throttle: float) -> None:
        """Hold new controls: elevator/flap deviations from trim [rad], absolute throttle."""
        self.u = np.array(
            [self.trim_u[0] + elevator_rad, self.trim_u[1] + flap_rad, throttle], dtype=float
        )

    def step(self) -> None:
        """One RK4 step of h (the real-time node's tick)."""
        self._integrate(self.step_s, 1)
        self.time_s += self.step_s

    def advance(self, duration_s: float) -> None:
        """Integrate ``duration_s`` in ``n = round(duration / h)`` equal steps (lockstep)."""
        if duration_s <= 0.0:
            return
        n = max(1, round(duration_s / self.step_s))
        self._integrate(duration_s / n, n)
        self.time_s += duration_s

    def _integrate(self, h: float, n: int) -> None:
        """``n`` RK4 steps of ``h`` straight into the compiled integrator (the hot path); on
        leaving the model's domain, :func:`~plant_sim.integrator.advance` names the state."""
        x, u, p, d = self.x, self.u, self.params, self.disturbance
        end, done = rk4_steps(x, u, p, d, h, n)
        if done < n or not in_domain(x):
            end = advance(x, u, p, d, h, n)
        self.x = end

    def run_sample(self, command: dict[str, float], period_s: float, delay_s: float = 0.0) -> None:
        """One lockstep sample: the old controls for ``delay_s``, then ``command`` to the end.

        ``command`` holds the ``controls`` frame's signals (``elevator_rad``, ``flap_rad``
        deviations, ``throttle`` absolute).  The plant ends ``period_s`` after it started.
        """
        self.advance(delay_s)
        self.apply(command["elevator_rad"], command["flap_rad"], command["throttle"])
        self.advance(period_s - delay_s)

    def sensors(self) -> dict[str, float]:
        """The true state as sensor signals (``airspeed_ft_s``, ``pitch_rad``, ...)."""
        return {SENSOR_SIGNALS[name]: float(v) for name, v in zip(STATE_NAMES, self.x, strict=True)}


def divergence(x: np.ndarray, limits: DivergenceLimits | DivergenceBounds) -> str | None:
    """Name the first state outside ``limits`` (with its value and range), or ``None``."""
    bounds = limits if isinstance(limits, DivergenceBounds) else DivergenceBounds.of(limits)
    for name, value, (low, high) in zip(STATE_NAMES, x.tolist(), bounds.ranges, strict=True):
        if not low <= value <= high:
            return f"{name} = {value:.4g} left [{low}, {high}]"
    return None


@dataclass(frozen=True)
class DivergenceBounds:
    """``simulation.divergence`` as (low, high) per state, read once for a hot loop."""

    ranges: tuple[tuple[float, float], ...]

    @classmethod
    def of(cls, limits: DivergenceLimits) -> DivergenceBounds:
        return cls(tuple(tuple(getattr(limits, _LIMIT_FIELDS[n])) for n in STATE_NAMES))
