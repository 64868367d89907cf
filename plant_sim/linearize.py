"""Linearization of the aircraft: analytic Jacobians (Tables 5–6, corrected), a numerical check,
and the augmented, scaled 7-state design model of Appendix D.

The analytic partials hold at any (x, u), not only at trim, and reduce to Tables 5–6 there.
They use only arithmetic and numpy functions, so they also accept complex parameters: a
complex step through them gives exact ``dA/dp`` and ``dB/dp`` for the sensitivity equations.
"""

from __future__ import annotations

import numpy as np

from plant_sim.model import derivatives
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

AUGMENTED_STATE_NAMES: tuple[str, ...] = ("alpha", "V", "theta", "q", "H", "int_V", "int_theta")
#: ERRATA 10: x2 (V), x5 (H) and x6 (int V) are divided by 100 in the design units.
DESIGN_SCALE = np.array([1.0, 100.0, 1.0, 1.0, 100.0, 100.0, 1.0])
#: Rows of the plant state that the integral action tracks: V (x6) and theta (x7).
TRACKED_STATES = (1, 2)


def analytic_jacobians(x, u, params) -> tuple[np.ndarray, np.ndarray]:
    """Analytic ``A = df/dx`` (5x5) and ``B = df/du`` (5x3) at ``(x, u)``.

    Accepts complex ``params`` (complex-step differentiation with respect to parameters).
    """
    p = np.asarray(params)
    alpha, airspeed, theta, q, altitude = (x[i] for i in range(5))
    elevator, flap, throttle = (u[i] for i in range(3))
    mass = p[W] / p[G]
    qs = 0.5 * p[RHO] * airspeed**2 * p[S]
    dqs_dv = p[RHO] * airspeed * p[S]
    gamma = theta - alpha
    sin_g, cos_g = np.sin(gamma), np.cos(gamma)
    cl = p[CL0] + p[CLA] * alpha + p[CLF] * flap
    cd = p[CD0] + p[CDCL] * cl**2 + p[CDF] * flap
    manifold = p[CPO] + p[CPH] * altitude + p[CPN] * p[N_RPM] + p[CPNT] * p[N_RPM] * throttle
    brake_hp = p[CBO] + p[CBN] * p[N_RPM] + p[CBP] * manifold + p[CBH] * altitude
    thrust_per_hp = p[NE] * (
        p[CTO] + p[CTV] * airspeed + p[CTH] * altitude + p[CTVH] * airspeed * altitude
    )
    cmcl = p[CMCL0] + p[XCG] / p[C]
    dtype = np.result_type(p.dtype, np.asarray(x).dtype, np.asarray(u).dtype)
    a = np.zeros((5, 5), dtype=dtype)
    b = np.zeros((5, 3), dtype=dtype)

    # alpha_dot = q - phi / (M V), phi = Q S Cl - W cos(gamma)
    phi = qs * cl - p[W] * cos_g
    mv = mass * airspeed
    a[0, 0] = -(qs * p[CLA] - p[W] * sin_g) / mv
    a[0, 1] = -dqs_dv * cl / mv + phi / (mass * airspeed**2)
    a[0, 2] = -p[W] * sin_g / mv
    a[0, 3] = 1.0
    b[0, 1] = -qs * p[CLF] / mv
    alpha_dot = q - phi / mv

    # V_dot = (T - Q S Cd - W sin(gamma)) / M, T = Bhp * thrust_per_hp
    a[1, 0] = (-qs * 2.0 * p[CDCL] * cl * p[CLA] + p[W] * cos_g) / mass
    a[1, 1] = (brake_hp * p[NE] * (p[CTV] + p[CTVH] * altitude) - dqs_dv * cd) / mass
    a[1, 2] = -p[W] * cos_g / mass
    a[1, 4] = (
        brake_hp * p[NE] * (p[CTH] + p[CTVH] * airspeed)
        + thrust_per_hp * (p[CBH] + p[CBP] * p[CPH])
    ) / mass
    b[1, 1] = -qs * (2.0 * p[CDCL] * cl * p[CLF] + p[CDF]) / mass
    b[1, 2] = thrust_per_hp * p[CBP] * p[CPNT] * p[N_RPM] / mass

    # theta_dot = q
    a[2, 3] = 1.0

    # q_dot = k (Cm0 + Cmcl Cl + Cme de + Cmf df - c/(2V) (alpha_dot + q)), k = Q S c / Iyy
    k = qs * p[C] / p[IYY]
    dk_dv = dqs_dv * p[C] / p[IYY]
    half_c_over_v = p[C] / (2.0 * airspeed)
    cm = (
        p[CM0] + cmcl * cl + p[CME] * elevator + p[CMF] * flap
        - half_c_over_v * (alpha_dot + q)
    )
    a[3, 0] = k * (cmcl * p[CLA] - half_c_over_v * a[0, 0])
    a[3, 1] = dk_dv * cm + k * (
        p[C] / (2.0 * airspeed**2) * (alpha_dot + q) - half_c_over_v * a[0, 1]
    )
    a[3, 2] = -k * half_c_over_v * a[0, 2]
    a[3, 3] = -k * half_c_over_v * 2.0
    b[3, 0] = k * p[CME]
    b[3, 1] = k * (cmcl * p[CLF] + p[CMF] - half_c_over_v * b[0, 1])

    # H_dot = V sin(gamma)
    a[4, 0] = -airspeed * cos_g
    a[4, 1] = sin_g
    a[4, 2] = airspeed * cos_g
    return a, b


def numerical_jacobians(x, u, params, method: str = "complex_step", step: float | None = None):
    """Numerical ``A`` and ``B`` of :func:`plant_sim.model.derivatives`.

    ``method`` is ``"complex_step"`` (exact to rounding; default step 1e-30) or ``"central"``
    (central differences with a relative step, default 1e-6).
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    point = np.concatenate([x, u])

    def f(z):
        return derivatives(z[:5], z[5:], params)

    jac = np.empty((5, 8))
    for j in range(8):
        if method == "complex_step":
            h = step or 1e-30
            z = point.astype(complex)
            z[j] += 1j * h
            jac[:, j] = f(z).imag / h
        elif method == "central":
            h = (step or 1e-6) * max(1.0, abs(point[j]))
            plus, minus = point.copy(), point.copy()
            plus[j] += h
            minus[j] -= h
            jac[:, j] = (f(plus) - f(minus)) / (2.0 * h)
        else:
            raise ValueError(f"unknown Jacobian method {method!r}; allowed: complex_step, central")
    return jac[:, :5], jac[:, 5:]


def augment(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 7-state model with x6 = int(V - Vref), x7 = int(theta - theta_ref) (section 3.1.3)."""
    n, m = b.shape
    tracked = len(TRACKED_STATES)
    a_aug = np.zeros((n + tracked, n + tracked), dtype=a.dtype)
    a_aug[:n, :n] = a
    for row, state in enumerate(TRACKED_STATES):
        a_aug[n + row, state] = 1.0
    b_aug = np.zeros((n + tracked, m), dtype=b.dtype)
    b_aug[:n] = b
    return a_aug, b_aug


def scale(a_aug: np.ndarray, b_aug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Design units of Appendix D: ``A_s = S^-1 A S``, ``B_s = S^-1 B`` (ERRATA 10)."""
    s = DESIGN_SCALE
    return a_aug * s[np.newaxis, :] / s[:, np.newaxis], b_aug / s[:, np.newaxis]


def design_model(x, u, params, augmented: bool = True, scaled: bool = True):
    """``(A, B)`` at ``(x, u)``: plain 5-state, augmented 7-state, or augmented and scaled."""
    a, b = analytic_jacobians(x, u, params)
    if augmented:
        a, b = augment(a, b)
        if scaled:
            a, b = scale(a, b)
    elif scaled:
        s = DESIGN_SCALE[:5]
        a, b = a * s[np.newaxis, :] / s[:, np.newaxis], b / s[:, np.newaxis]
    return a, b
