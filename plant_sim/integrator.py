"""Fixed-step fourth-order Runge–Kutta with the input held over the step (zero-order hold).

The functions are compiled with numba (see :mod:`plant_sim._jit`): one plant step costs well
under a microsecond, so the real-time node keeps its 1 ms deadline and offline runs go far
faster than real time.  They report leaving the model's domain through a flag rather than an
exception (compiled code cannot format messages); :func:`step` and :func:`advance` turn that
flag into a :class:`~plant_sim.errors.ModelDomainError` naming the state.
"""

from __future__ import annotations

import numpy as np

from plant_sim._jit import njit
from plant_sim.model import check_domain, derivatives_into, in_domain


@njit
def rk4_into(x, u, p, d, h, out, k1, k2, k3, k4, tmp):
    """One RK4 step of size ``h`` from ``x`` with ``u`` held; result written into ``out``."""
    derivatives_into(x, u, p, d, k1)
    for i in range(5):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    derivatives_into(tmp, u, p, d, k2)
    for i in range(5):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    derivatives_into(tmp, u, p, d, k3)
    for i in range(5):
        tmp[i] = x[i] + h * k3[i]
    derivatives_into(tmp, u, p, d, k4)
    for i in range(5):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out


@njit
def rk4_steps(x, u, p, d, h, n):
    """Take ``n`` RK4 steps with ``u`` held; return ``(x_end, steps_done)``.

    ``steps_done < n`` means the state left the model's domain after that many steps; ``x_end``
    is then the last in-domain state.
    """
    state = x.copy()
    nxt = np.empty(5)
    k1 = np.empty(5)
    k2 = np.empty(5)
    k3 = np.empty(5)
    k4 = np.empty(5)
    tmp = np.empty(5)
    for i in range(n):
        rk4_into(state, u, p, d, h, nxt, k1, k2, k3, k4, tmp)
        if not in_domain(nxt):
            return state, i
        state[:] = nxt
    return state, n


def advance(x, u, params, d, h: float, n: int = 1) -> np.ndarray:
    """Integrate ``n`` steps of size ``h`` [s] from ``x`` holding ``u``; return the new state.

    Raises :class:`~plant_sim.errors.ModelDomainError` if the trajectory leaves the model's domain.
    """
    x = np.ascontiguousarray(x, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    p = np.ascontiguousarray(params, dtype=float)
    dist = np.zeros(5) if d is None else np.ascontiguousarray(d, dtype=float)
    check_domain(x, "initial state")
    end, done = rk4_steps(x, u, p, dist, float(h), int(n))
    if done < n:
        scratch = [np.empty(5) for _ in range(6)]
        outside = rk4_into(end, u, p, dist, float(h), *scratch)
        check_domain(outside, f"state after RK4 step {done + 1} of {n} (h = {h} s)")
    return end


def step(x, u, params, d=None, h: float = 1e-3) -> np.ndarray:
    """One RK4 step (see :func:`advance`)."""
    return advance(x, u, params, d, h, 1)


def rk4(rates, z: np.ndarray, h: float, k1: np.ndarray | None = None) -> np.ndarray:
    """One RK4 step of ``h`` of ``dz/dt = rates(z)`` for any state (not compiled).

    The continuous reference integrates the aircraft and the continuous controller as one
    state with it; the plant's own steps use the compiled :func:`rk4_into`.  ``k1``:
    ``rates(z)`` if the caller has it already.
    """
    k1 = rates(z) if k1 is None else k1
    k2 = rates(z + 0.5 * h * k1)
    k3 = rates(z + 0.5 * h * k2)
    k4 = rates(z + h * k3)
    return z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
