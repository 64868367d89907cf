"""Equilibria of the aircraft: the thesis's closed form (eqs. 2.11–2.15) and a numerical trim.

Both solve level flight (q = 0, gamma = 0 so alpha = theta) at a given airspeed, altitude and
pitch angle for the three controls.  A trim outside the configured absolute control limits is a
:class:`~plant_sim.errors.TrimError` that names the control and where it would have to go.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from config.aircraft_schema import AircraftConfig, FlightCondition
from plant_sim.errors import TrimError
from plant_sim.model import INPUT_NAMES, STATE_NAMES, derivatives
from plant_sim.parameters import parameter_vector

_LIMIT_FIELDS = {"elevator": "elevator_rad", "flap": "flap_rad", "throttle": "throttle"}


@dataclass(frozen=True)
class TrimPoint:
    """An equilibrium: state ``x`` (5,), controls ``u`` (3,), and the residual ``||f(x, u)||``."""

    x: np.ndarray
    u: np.ndarray
    residual: float
    method: str

    def as_dict(self) -> dict:
        """The ``rig trim --json`` layout."""
        return {
            "state": dict(zip(STATE_NAMES, map(float, self.x), strict=True)),
            "controls": dict(zip(INPUT_NAMES, map(float, self.u), strict=True)),
            "residual": float(self.residual),
            "method": self.method,
        }


def closed_form_trim(aircraft: AircraftConfig, condition: FlightCondition) -> TrimPoint:
    """Level-flight equilibrium from eqs. 2.11–2.15 (X4 = 0, X3 = X1 = theta)."""
    a = aircraft
    airspeed, altitude, alpha = condition.V, condition.H, condition.theta
    qs = 0.5 * a.rho * airspeed**2 * a.S
    flap = (-a.Cl0 - a.Cla * alpha + a.W / qs) / a.Clf  # 2.13, cos(X3 - X1) = 1
    cl = a.Cl0 + a.Cla * alpha + a.Clf * flap
    elevator = -(a.Cmcl * cl + a.Cm0 + a.Cmf * flap) / a.Cme  # 2.14
    cd = a.Cd0 + a.Cdcl * cl**2 + a.Cdf * flap
    thrust_per_hp = a.Ne * (
        a.Cto + a.Ctv * airspeed + a.Cth * altitude + a.Ctvh * airspeed * altitude
    )
    throttle_gain = a.Cbp * a.Cpnt * a.N
    if throttle_gain == 0.0 or thrust_per_hp == 0.0:
        raise TrimError(
            f"no throttle trim: the throttle has no effect on thrust (Cbp*Cpnt*N = {throttle_gain},"
            f" Ne*(Cto + Ctv V + Cth H + Ctvh V H) = {thrust_per_hp}); check aircraft.Cpnt, "
            "aircraft.Cbp and the thrust coefficients"
        )
    throttle = (  # 2.15: Ne Bhp (...) = Q S Cd
        qs * cd / thrust_per_hp
        - a.Cbo
        - a.Cbp * a.Cpo
        - a.N * (a.Cbn + a.Cbp * a.Cpn)
        - (a.Cbh + a.Cbp * a.Cph) * altitude
    ) / throttle_gain
    x = np.array([alpha, airspeed, alpha, 0.0, altitude])
    u = np.array([elevator, flap, throttle])
    return _finish(aircraft, condition, x, u, "closed_form")


def numerical_trim(aircraft: AircraftConfig, condition: FlightCondition) -> TrimPoint:
    """Solve ``f(x, u) = 0`` with scipy for alpha and the three controls (V, H, theta given)."""
    params = parameter_vector(aircraft)
    guess = closed_form_trim_unchecked(aircraft, condition)

    def residual(unknowns: np.ndarray) -> np.ndarray:
        alpha, elevator, flap, throttle = unknowns
        x = np.array([alpha, condition.V, condition.theta, 0.0, condition.H])
        xdot = derivatives(x, np.array([elevator, flap, throttle]), params)
        return xdot[[0, 1, 3, 4]]

    start = np.array([guess.x[0], *guess.u])
    solution = root(residual, start, method="hybr", options={"xtol": 1e-13})
    alpha, elevator, flap, throttle = solution.x
    x = np.array([alpha, condition.V, condition.theta, 0.0, condition.H])
    if not solution.success:
        raise TrimError(
            f"no level-flight equilibrium found at V={condition.V} ft/s, H={condition.H} ft, "
            f"theta={condition.theta} rad: {solution.message}"
        )
    return _finish(aircraft, condition, x, np.array([elevator, flap, throttle]), "numerical")


def closed_form_trim_unchecked(aircraft: AircraftConfig, condition: FlightCondition) -> TrimPoint:
    """The closed-form trim without the control-limit check (a starting guess)."""
    try:
        return closed_form_trim(aircraft, condition)
    except TrimError as exc:
        point = getattr(exc, "point", None)  # set when only the control limits failed
        if point is None:
            raise
        return point


def trim(
    aircraft: AircraftConfig, condition: FlightCondition, method: str = "numerical"
) -> TrimPoint:
    """Trim by ``method`` (``"numerical"`` or ``"closed_form"``)."""
    solvers = {"numerical": numerical_trim, "closed_form": closed_form_trim}
    if method not in solvers:
        raise TrimError(f"unknown trim method {method!r}; allowed: {', '.join(solvers)}")
    return solvers[method](aircraft, condition)


def _finish(
    aircraft: AircraftConfig, condition: FlightCondition, x: np.ndarray, u: np.ndarray, method: str
) -> TrimPoint:
    residual = float(np.linalg.norm(derivatives(x, u, parameter_vector(aircraft))))
    point = TrimPoint(x=x, u=u, residual=residual, method=method)
    problems = []
    for name, value in zip(INPUT_NAMES, u, strict=True):
        low, high = getattr(aircraft.limits, _LIMIT_FIELDS[name])
        if not low <= value <= high:
            problems.append(
                f"{name} would have to be {value:.4f} (allowed {low} .. {high}, "
                f"aircraft.limits.{_LIMIT_FIELDS[name]})"
            )
    if problems:
        error = TrimError(
            f"no equilibrium within the controls' limits at V={condition.V} ft/s, "
            f"H={condition.H} ft, theta={condition.theta} rad: " + "; ".join(problems)
        )
        error.point = point
        raise error
    return point
