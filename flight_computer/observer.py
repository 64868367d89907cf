"""The reduced-order observer of Appendix A: partition, gain K, and G1, G2, G3.

With z = T x, z1 = y = [V, theta, H, x6, x7] (measured and integrator states) and
z2 = [alpha, q] (estimated), the observer is

    dw2/dt = G1 w2 + G2 y + G3 u,   z2_hat = w2 + K y,
    G1 = A22 - K A12,  G2 = A21 - K A11 + G1 K,  G3 = B2 - K B1,

and its error e = z2_hat - z2 obeys de/dt = G1 e.  The same formulas hold for a discrete model
(z[k+1] = Ad z[k] + Bd u[k]); then w2[k+1] = G1 w2[k] + G2 y[k] + G3 u[k] and e[k+1] = G1 e[k].
Everything here is in the scaled design units (ERRATA 10).  Plain arrays in, plain arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from flight_computer.errors import DesignError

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


def check_observable(a22: np.ndarray, a12: np.ndarray) -> None:
    """Raise :class:`DesignError` unless (A22, A12) is observable (needed to place eig(G1))."""
    rank = np.linalg.matrix_rank(control.obsv(a22, a12))
    if rank < a22.shape[0]:
        raise DesignError(
            f"observer design: (A22, A12) is not observable (rank {rank} < {a22.shape[0]}); "
            "alpha and q cannot be estimated from V, theta, H"
        )


def riccati_gain(
    a22: np.ndarray, a12: np.ndarray, q_diag, r_diag, discrete: bool = False
) -> np.ndarray:
    """Dual-LQR gain K (2x5): K^T = lqr(A22^T, A12^T, diag(q), diag(r)) (dlqr if discrete)."""
    solver = control.dlqr if discrete else control.lqr
    gain_t, _, _ = solver(a22.T, a12.T, np.diag(q_diag), np.diag(r_diag))
    return np.asarray(gain_t).T


def placed_gain(a22: np.ndarray, a12: np.ndarray, poles) -> np.ndarray:
    """Gain K (2x5) with eig(A22 - K A12) = ``poles`` (continuous [1/s] or discrete z)."""
    try:
        gain_t = control.place(a22.T, a12.T, np.asarray(poles))
    except Exception as exc:  # noqa: BLE001 - python-control raises several types here
        raise DesignError(f"observer design: cannot place poles {list(poles)}: {exc}") from None
    return np.asarray(gain_t).T


def build_observer(
    a: np.ndarray,
    b: np.ndarray,
    gain: np.ndarray,
    discrete: bool = False,
    sample_time_s: float | None = None,
) -> ReducedObserver:
    """G1, G2, G3 of gain ``K`` (2x5) for the model (A 7x7, B 7x3); checks that G1 is stable.

    Raises
    ------
    DesignError
        K has the wrong shape, or eig(G1) is not in the open left half plane (continuous)
        or inside the unit circle (discrete).
    """
    parts = partition(a, b)
    k = np.asarray(gain, dtype=float)
    if k.shape != (2, N_MEASURED):
        raise DesignError(f"observer design: K must be 2x5, got {k.shape}")
    check_observable(parts["A22"], parts["A12"])
    g1 = parts["A22"] - k @ parts["A12"]
    g2 = parts["A21"] - k @ parts["A11"] + g1 @ k
    g3 = parts["B2"] - k @ parts["B1"]
    poles = np.linalg.eigvals(g1)
    unstable = np.any(np.abs(poles) >= 1.0) if discrete else np.any(poles.real >= 0.0)
    if unstable:
        raise DesignError(
            f"observer design: error dynamics eig(G1) = {np.round(poles, 4).tolist()} are not "
            f"{'inside the unit circle' if discrete else 'in the left half plane'}"
        )
    return ReducedObserver(
        K=k, G1=g1, G2=g2, G3=g3, T=transformation(), poles=poles,
        discrete=discrete, sample_time_s=sample_time_s, **parts,
    )  # fmt: skip
