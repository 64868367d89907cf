"""The nonlinear longitudinal aircraft of Jackson (1977), eqs. 2.4–2.10 as corrected in ERRATA.

State ``x = [alpha, V, theta, q, H]`` (rad, ft/s, rad, rad/s, ft), input
``u = [elevator, flap, throttle]`` (rad, rad, 0..1, absolute values, not deviations), parameter
vector ``p`` from :func:`plant_sim.parameters.parameter_vector`, and an optional constant
disturbance ``d`` (shape 5) added to ``xdot`` (section 3.3.2b).

The equations (small-angle body axes, gamma = theta - alpha, Q = rho V^2 / 2)::

    alpha_dot = q - (Q S Cl - W cos gamma) / (M V)
    V_dot     = (T - Q S Cd - W sin gamma) / M
    theta_dot = q
    q_dot     = Q S c / Iyy * (Cm0 + Cmcl Cl + Cme de + Cmf df - c / (2 V) (alpha_dot + q))
    H_dot     = V sin gamma

with Cl = Cl0 + Cla alpha + Clf df, Cd = Cd0 + Cdcl Cl^2 + Cdf df, Cmcl = Cmcl0 + Xcg / c and the
propeller thrust T = Ne Bhp (Cto + Ctv V + Cth H + Ctvh V H), Bhp = Cbo + Cbn N + Cbp Map + Cbh H,
Map = Cpo + Cph H + Cpn N + Cpnt N dt.  The pitch-damping term uses the model's own alpha_dot
(without ``d``).

:func:`derivatives_into` is compiled with numba when available; its pure-Python original
(``derivatives_into.py_func``) also accepts complex arrays, which the complex-step checks use.
"""

from __future__ import annotations

import numpy as np

from plant_sim._jit import njit
from plant_sim.errors import ModelDomainError
from plant_sim.parameters import (
    CBH,
    CBN,
    CBO,
    CBP,
    CD0,
    CDCL,
    CDF,
    CL0,
    CLA,
    CLF,
    CM0,
    CMCL0,
    CME,
    CMF,
    CPH,
    CPN,
    CPNT,
    CPO,
    CTH,
    CTO,
    CTV,
    CTVH,
    IYY,
    N_RPM,
    NE,
    RHO,
    XCG,
    C,
    G,
    S,
    W,
)  # fmt: skip

STATE_NAMES: tuple[str, ...] = ("alpha", "V", "theta", "q", "H")
INPUT_NAMES: tuple[str, ...] = ("elevator", "flap", "throttle")
STATE_UNITS: tuple[str, ...] = ("rad", "ft/s", "rad", "rad/s", "ft")
INPUT_UNITS: tuple[str, ...] = ("rad", "rad", "-")
ALPHA, V, THETA, Q, H = range(5)

#: Physical domain of the model: |alpha| and |theta| below these [rad], V above this [ft/s].
MAX_ABS_ALPHA = 1.2
MAX_ABS_THETA = 1.5
MIN_AIRSPEED = 1.0


@njit
def derivatives_into(x, u, p, d, out):
    """Write ``xdot = f(x, u, p) + d`` into ``out`` (all 1-D arrays; see module docstring)."""
    alpha = x[0]
    airspeed = x[1]
    theta = x[2]
    q = x[3]
    altitude = x[4]
    elevator = u[0]
    flap = u[1]
    throttle = u[2]
    mass = p[W] / p[G]
    dynamic_pressure_area = 0.5 * p[RHO] * airspeed * airspeed * p[S]
    gamma = theta - alpha
    cl = p[CL0] + p[CLA] * alpha + p[CLF] * flap
    cd = p[CD0] + p[CDCL] * cl * cl + p[CDF] * flap
    manifold = p[CPO] + p[CPH] * altitude + p[CPN] * p[N_RPM] + p[CPNT] * p[N_RPM] * throttle
    brake_hp = p[CBO] + p[CBN] * p[N_RPM] + p[CBP] * manifold + p[CBH] * altitude
    thrust = (
        p[NE]
        * brake_hp
        * (p[CTO] + p[CTV] * airspeed + p[CTH] * altitude + p[CTVH] * airspeed * altitude)
    )
    alpha_dot = q - (dynamic_pressure_area * cl - p[W] * np.cos(gamma)) / (mass * airspeed)
    cmcl = p[CMCL0] + p[XCG] / p[C]
    cm = (
        p[CM0]
        + cmcl * cl
        + p[CME] * elevator
        + p[CMF] * flap
        - p[C] / (2.0 * airspeed) * (alpha_dot + q)
    )
    out[0] = alpha_dot + d[0]
    out[1] = (thrust - dynamic_pressure_area * cd - p[W] * np.sin(gamma)) / mass + d[1]
    out[2] = q + d[2]
    out[3] = dynamic_pressure_area * p[C] / p[IYY] * cm + d[3]
    out[4] = airspeed * np.sin(gamma) + d[4]
    return out


@njit
def in_domain(x):
    """True when ``x`` is finite and inside the model's physical domain."""
    for value in x:
        if not np.isfinite(value):
            return False
    return x[1] > MIN_AIRSPEED and abs(x[0]) < MAX_ABS_ALPHA and abs(x[2]) < MAX_ABS_THETA


def check_domain(x: np.ndarray, where: str = "state") -> None:
    """Raise :class:`ModelDomainError` naming the offending state if ``x`` is out of domain."""
    x = np.asarray(x)
    if np.iscomplexobj(x) or in_domain(np.asarray(x, dtype=float)):
        return
    values = ", ".join(f"{n}={v:.6g}" for n, v in zip(STATE_NAMES, x, strict=True))
    raise ModelDomainError(
        f"{where} out of the model's domain ({values}); allowed: finite values, "
        f"V > {MIN_AIRSPEED} ft/s, |alpha| < {MAX_ABS_ALPHA} rad, |theta| < {MAX_ABS_THETA} rad"
    )


def derivatives(x, u, params, d=None) -> np.ndarray:
    """Return ``xdot = f(x, u, params) + d`` (shape (5,)), refusing out-of-domain input.

    Parameters
    ----------
    x : array_like, shape (5,)
        ``[alpha, V, theta, q, H]`` in rad, ft/s, rad, rad/s, ft.
    u : array_like, shape (3,)
        ``[elevator, flap, throttle]``: absolute positions (rad, rad, 0..1).
    params : ndarray, shape (len(PARAMETER_NAMES),)
        From :func:`plant_sim.parameters.parameter_vector`.
    d : array_like, shape (5,), optional
        Constant disturbance added to ``xdot`` (default zero).
    """
    x = np.asarray(x)
    u = np.asarray(u)
    complex_input = any(np.iscomplexobj(a) for a in (x, u, params, d) if a is not None)
    dtype = complex if complex_input else float
    x = x.astype(dtype)
    u = u.astype(dtype)
    p = np.asarray(params, dtype=dtype)
    dist = np.zeros(5, dtype=dtype) if d is None else np.asarray(d, dtype=dtype)
    if x.shape != (5,) or u.shape != (3,) or dist.shape != (5,):
        raise ModelDomainError(
            f"shapes must be x (5,), u (3,), d (5,); got {x.shape}, {u.shape}, {dist.shape}"
        )
    check_domain(x)
    if not np.all(np.isfinite(u)):
        raise ModelDomainError(f"non-finite control input u = {u.tolist()}")
    out = np.empty(5, dtype=dtype)
    if complex_input:
        return derivatives_into.py_func(x, u, p, dist, out)
    return derivatives_into(x, u, p, dist, out)
