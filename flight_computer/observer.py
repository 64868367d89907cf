"""The reduced-order observer of Appendix A: partition, gain K, and G1, G2, G3.

With z = T x, z1 = y = [V, theta, H, x6, x7] (measured and integrator states) and
z2 = [alpha, q] (estimated), the observer is

    dw2/dt = G1 w2 + G2 y + G3 u,   z2_hat = w2 + K y,
    G1 = A22 - K A12,  G2 = A21 - K A11 + G1 K,  G3 = B2 - K B1,

and its error e = z2_hat - z2 obeys de/dt = G1 e.  The same formulas hold for a discrete model
(z[k+1] = Ad z[k] + Bd u[k]); then w2[k+1] = G1 w2[k] + G2 y[k] + G3 u[k] and e[k+1] = G1 e[k].
Everything here is in the scaled design units (ERRATA 10).  Plain arrays in, plain arrays out.
This module holds the observer the flight computer runs (numpy only: a node that reads a
stored design never imports python-control); :mod:`flight_computer.observer_design` makes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Section 3.2's T: z = T x, z = [V, theta, H, x6, x7, alpha, q] from x = [alpha, V, theta, q,
#: H, x6, x7].  Row i of T picks state OBSERVER_ORDER[i].
OBSERVER_ORDER: tuple[int, ...] = (1, 2, 4, 5, 6, 0, 3)
#: Number of measured-or-known components z1 = y.
N_MEASURED = 5


def transformation() -> np.ndarray:
    """The 7x7 permutation T of section 3.2 (z = T x; T^-1 = T^T)."""
    return np.eye(7)[list(OBSERVER_ORDER)]


@dataclass(frozen=True)
class ReducedObserver:
    """A reduced-order observer in scaled units (shapes for the 7-state augmented model).

    Attributes
    ----------
    K : ndarray (2, 5)
        Gain; rows z2 = [alpha, q], columns y = [V/100, theta, H/100, x6/100, x7].
    G1 : ndarray (2, 2)
        Error dynamics A22 - K A12 (continuous [1/s] or discrete transition).
    G2 : ndarray (2, 5)
        Measurement input A21 - K A11 + G1 K.
    G3 : ndarray (2, 3)
        Control input B2 - K B1 (u = deviations from trim [rad, rad, -]).
    T : ndarray (7, 7)
        Permutation z = T x.
    A11, A12, A21, A22, B1, B2 : ndarray
        Partition of T A T^-1 (5x5, 5x2, 2x5, 2x2) and T B (5x3, 2x3).
    poles : ndarray (2,), complex
        eig(G1): continuous poles [1/s], or discrete eigenvalues when ``discrete``.
    discrete : bool
        The partition is of a discrete model at ``sample_time_s``.
    sample_time_s : float or None
        The discrete model's T [s]; ``None`` for a continuous observer.
    """

    K: np.ndarray
    G1: np.ndarray
    G2: np.ndarray
    G3: np.ndarray
    T: np.ndarray
    A11: np.ndarray
    A12: np.ndarray
    A21: np.ndarray
    A22: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    poles: np.ndarray
    discrete: bool = False
    sample_time_s: float | None = None


def partition(a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
    """``T A T^-1`` and ``T B`` cut into A11, A12, A21, A22, B1, B2 (Appendix A)."""
    t = transformation()
    at, bt = t @ a @ t.T, t @ b
    n = N_MEASURED
    return {
        "A11": at[:n, :n], "A12": at[:n, n:], "A21": at[n:, :n], "A22": at[n:, n:],
        "B1": bt[:n], "B2": bt[n:],
    }  # fmt: skip
