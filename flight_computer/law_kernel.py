"""The control law's sample as one compiled function (numba), the hot path of every harness.

:func:`law_sample` performs exactly the arithmetic of the law's step (see
:mod:`flight_computer.law`'s module docstring), operation by operation and in the same order,
with matrix-vector products through ``np.dot`` (numba calls the same BLAS ``gemv`` as NumPy's
``@``), so its outputs are bit-identical to the NumPy formulation (``tests/test_law_speed.py``
compares them against a recorded run).  All arrays are float64 and C-contiguous.

Layouts
-------
``gains``   : the packed matrices, in the order of :data:`GAIN_ORDER`, each flattened (C order).
``shapes``  : int64 (7, 2), the shape of each packed matrix.
``consts``  : [m_trim (nm), m_scale (nm), r_trim (2), r_scale (2), u_low (3), u_high (3),
              int_scale (2), trim_alpha, trim_q, trim_throttle, a_prev, a_cur, b_prev, b_cur].
``state``   : [s (2), e_prev (2), u_prev (3), sat_prev, w (nw)], updated in place.
``out``     : [u_out (3), sat_out, x6, x7, alpha_hat, q_hat, w_report (nw)], written in place.
Saturation is a bit mask: bit i set when channel i was clipped.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The packed gain matrices: u = fz z + fw w, and the observer's k, phi, gy, gu, gr.
GAIN_ORDER: tuple[str, ...] = ("fz", "fw", "k", "phi", "gy", "gu", "gr")


def pack_gains(matrices: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(gains, shapes) for :func:`law_sample`; absent matrices are packed as (0, 0)."""
    parts, shapes = [], []
    for name in GAIN_ORDER:
        value = np.ascontiguousarray(matrices.get(name, np.zeros((0, 0))), dtype=float)
        parts.append(value.ravel())
        shapes.append(value.shape)
    return np.concatenate(parts), np.array(shapes, dtype=np.int64)


@njit(cache=True)
def _matrix(gains, shapes, index):
    start = 0
    for i in range(index):
        start += shapes[i, 0] * shapes[i, 1]
    rows, cols = shapes[index, 0], shapes[index, 1]
    return gains[start : start + rows * cols].reshape((rows, cols))


@njit(cache=True)
def law_sample(values, r_abs, gains, shapes, consts, state, observer, one_sample, start, out):
    """One sample of the law (see the module docstring for the layouts).

    Parameters
    ----------
    values : ndarray (nm,)
        Measured [V, theta, H] (observer) or [alpha, V, theta, q, H] (full state), absolute.
    r_abs : ndarray (2,)
        Absolute set points [V_ref, theta_ref].
    observer, one_sample : bool
        Observer mode; ``delay_one_sample``.
    start : ndarray (2,) or empty
        Observer start values [alpha, q] deviations (used when ``state``'s observer is to be
        started at this sample: ``start.size == 2``).

    Returns
    -------
    bool
        ``False`` when a value of the step was not finite (NaN, inf, overflow): then neither
        ``state`` nor ``out`` was touched.
    """
    nm = values.size
    m = (values - consts[0:nm]) / consts[nm : 2 * nm]
    c = 2 * nm
    r = (r_abs - consts[c : c + 2]) / consts[c + 2 : c + 4]
    c += 4
    u_low, u_high = consts[c : c + 3], consts[c + 3 : c + 6]
    int_scale = consts[c + 6 : c + 8]
    trim_alpha, trim_q, trim_throttle = consts[c + 8], consts[c + 9], consts[c + 10]
    a_prev, a_cur, b_prev, b_cur = consts[c + 11], consts[c + 12], consts[c + 13], consts[c + 14]
    iv = 0 if observer else 1
    e = np.empty(2)
    e[0] = m[iv] - r[0]
    e[1] = m[iv + 1] - r[1]
    s, e_prev = state[0:2], state[2:4]
    integ = s + a_prev * e_prev + a_cur * e
    z = np.concatenate((m, integ))
    fz, fw, k = _matrix(gains, shapes, 0), _matrix(gains, shapes, 1), _matrix(gains, shapes, 2)
    nw = fw.shape[1]
    w = state[8 : 8 + nw].copy()
    if start.size == 2:
        w = start - np.dot(k, z)
    u = np.dot(fz, z) + np.dot(fw, w)
    clipped = np.minimum(np.maximum(u, u_low), u_high)
    sat = 0.0
    for i in range(3):
        if u[i] != clipped[i]:
            sat += 2.0**i
    if one_sample:
        u_out = state[4:7].copy()
        sat_out = state[7]
    else:
        u_out, sat_out = clipped, sat
    if observer:
        alpha_q = w + np.dot(k, z)
        phi, gy = _matrix(gains, shapes, 3), _matrix(gains, shapes, 4)
        gu, gr = _matrix(gains, shapes, 5), _matrix(gains, shapes, 6)
        w_next = np.dot(phi, w) + np.dot(gy, z) + np.dot(gu, u_out) + np.dot(gr, r)
    else:
        alpha_q = np.empty(2)
        alpha_q[0], alpha_q[1] = m[0], m[3]
        w_next = w
    s_next = s + b_prev * e_prev + b_cur * e
    if not (
        np.isfinite(u).all() and np.isfinite(integ).all() and np.isfinite(alpha_q).all()
        and np.isfinite(w_next).all() and np.isfinite(s_next).all()
    ):
        return False
    out[0:3] = u_out
    out[2] = u_out[2] + trim_throttle
    out[3] = sat_out
    out[4:6] = integ * int_scale
    out[6] = alpha_q[0] + trim_alpha
    out[7] = alpha_q[1] + trim_q
    out[8 : 8 + nw] = w
    if one_sample:
        state[4:7] = clipped
        state[7] = sat
    state[8 : 8 + nw] = w_next
    state[0:2] = s_next
    state[2:4] = e
    return True
