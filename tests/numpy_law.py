"""The control law's NumPy formulation, as it was before the compiled kernel (commit 0675fda).

:class:`NumpyLaw` runs ``ControlLaw.step`` of that commit, operation for operation, on the
gains, scaling and settings of a given :class:`~flight_computer.law.ControlLaw`.  Both run on
this machine's NumPy and BLAS, so the kernel must equal it bit for bit on any machine; the
recorded outputs of ``tests/data/law_reference.npz`` are bit-identical only on a machine whose
LAPACK and BLAS kernels round as the recording machine's did (``tests/test_law_speed.py``).
Test support only.
"""

from __future__ import annotations

import numpy as np

from flight_computer.law import _INTEGRATOR_COEFFICIENTS, ControlLaw
from flight_computer.signals import Command, Measurement, Setpoint


class NumpyLaw:
    """The pre-kernel law step on ``law``'s gains (a fresh state: :meth:`reset`)."""

    def __init__(self, law: ControlLaw) -> None:
        settings = law.settings
        t = settings.sample_time_s
        self.settings = settings
        self.io = law.scaling
        self._observer_mode = settings.measurement == "observer"
        a_prev, a_cur, b_prev, b_cur = _INTEGRATOR_COEFFICIENTS[settings.integrator_discretization]
        self._a_prev, self._a_cur, self._b_prev, self._b_cur = (
            a_prev * t, a_cur * t, b_prev * t, b_cur * t)
        self._tracked = self.io.tracked_rows
        gains = law.gains()
        self._fz, self._fw = gains["fz"], gains["fw"]
        if self._observer_mode:
            self._k, self._phi, self._gy, self._gu, self._gr = (
                gains[name] for name in ("k", "phi", "gy", "gu", "gr"))
        self.reset()

    def reset(self) -> None:
        """Integrators, held command and observer as at the start of a run."""
        self._s = np.zeros(2)
        self._e_prev = np.zeros(2)
        self._u_prev = np.zeros(3)
        self._sat_prev: frozenset[str] = frozenset()
        self._w = np.zeros(2 if self._observer_mode else 0)
        self._start_observer = self._observer_mode

    def _init_observer(self, measurement: Measurement, z: np.ndarray) -> None:
        alpha = 0.0 if measurement.alpha is None else measurement.alpha - self.io.trim_x[0]
        q = 0.0 if measurement.q is None else measurement.q - self.io.trim_x[3]
        self._w = np.array([alpha, q]) - self._k @ z
        self._start_observer = False

    def step(self, measurement: Measurement, setpoint: Setpoint | None = None) -> Command:
        """One sample (commit 0675fda's ``ControlLaw.step``)."""
        m = self.io.measurement_scaled(measurement)
        r = self.io.setpoint_scaled(setpoint)
        e = m[self._tracked] - r
        integ = self._s + self._a_prev * self._e_prev + self._a_cur * e
        z = np.concatenate([m, integ])
        if self._start_observer:
            self._init_observer(measurement, z)
        w = self._w
        u_cmd, sat = self.io.saturate(self._fz @ z + self._fw @ w)
        if self.settings.delay_one_sample:
            u_out, sat_out = self._u_prev, self._sat_prev
            self._u_prev, self._sat_prev = u_cmd, sat
        else:
            u_out, sat_out = u_cmd, sat
        if self._observer_mode:
            alpha_q = w + self._k @ z
            self._w = self._phi @ w + self._gy @ z + self._gu @ u_out + self._gr @ r
            w_report = w
        else:
            alpha_q = m[[0, 3]]
            w_report = None
        self._s = self._s + self._b_prev * self._e_prev + self._b_cur * e
        self._e_prev = e
        return self.io.command(u_out, sat_out, integ, w_report, alpha_q)
