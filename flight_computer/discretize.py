"""Sampled equivalents of continuous linear dynamics (plain arrays in, plain arrays out).

Used when a law or an analysis is *built*, never inside a sampled step.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from flight_computer.errors import DesignError

METHODS = ("zoh", "euler", "tustin")


def zoh(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH equivalent: ``Phi = e^(A t)``, ``Gamma = int_0^t e^(A s) ds B``.

    Parameters
    ----------
    a : ndarray (n, n)
    b : ndarray (n, m)
    t : float
        Hold interval [s]; ``t = 0`` gives ``(I, 0)``.
    """
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    e = expm(block * t)
    return e[:n, :n], e[:n, n:]


def zoh_delayed(
    a: np.ndarray, b: np.ndarray, t: float, tau: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH equivalent with an input delay ``0 <= tau < t``.

    With u[k] applied from ``k t + tau`` and u[k-1] held before it,
    ``x[k+1] = Phi x[k] + Gamma0 u[k] + Gamma1 u[k-1]``, where
    ``Gamma0 = int_0^(t - tau) e^(A s) ds B`` and
    ``Gamma1 = e^(A (t - tau)) int_0^tau e^(A s) ds B``.

    Returns
    -------
    Phi (n, n), Gamma0 (n, m), Gamma1 (n, m)
    """
    if not 0.0 <= tau < t:
        raise DesignError(f"delayed ZOH: need 0 <= tau < T, got tau={tau}, T={t}")
    phi_late, gamma0 = zoh(a, b, t - tau)
    phi_tau, gamma_tau = zoh(a, b, tau)
    return phi_late @ phi_tau, gamma0, phi_late @ gamma_tau


def discretize(a: np.ndarray, b: np.ndarray, t: float, method: str):
    """``(Phi, Gamma)`` of ``dx/dt = A x + B v`` with v held over the sample.

    ``zoh``: exact (matrix exponential).  ``euler``: ``Phi = I + A t``, ``Gamma = B t``.
    ``tustin``: ``Phi = (I - A t/2)^-1 (I + A t/2)``, ``Gamma = (I - A t/2)^-1 B t`` (the state
    equation of the bilinear transform, scipy's ``gbt`` with alpha = 1/2; the output-correction
    term is omitted so that the update stays causal and the law has no algebraic loop).
    """
    n = a.shape[0]
    eye = np.eye(n)
    if method == "zoh":
        return zoh(a, b, t)
    if method == "euler":
        return eye + a * t, b * t
    if method == "tustin":
        left = eye - a * (t / 2.0)
        return np.linalg.solve(left, eye + a * (t / 2.0)), np.linalg.solve(left, b * t)
    raise DesignError(f"unknown discretization {method!r}; allowed: {', '.join(METHODS)}")
