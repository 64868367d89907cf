"""The reduced-order observer's design: its gain K (dual LQR or placed poles) and G1, G2, G3.

Design time only (python-control); the observer itself, and its partition of the model, are in
:mod:`flight_computer.observer`.
"""

from __future__ import annotations

import control
import numpy as np

from flight_computer.errors import DesignError
from flight_computer.observer import N_MEASURED, ReducedObserver, partition, transformation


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
