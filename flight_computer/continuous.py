"""The controller as continuous dynamics (the thesis's DEC-10 runs): for offline integration.

State c = [x6/100, x7, w_alpha, w_q] (scaled; no w in ``full_state`` mode):

    d(x6/100)/dt = (V - V_ref)/100,  dx7/dt = theta - theta_ref,
    dw/dt = G1 w + G2 y + G3 u + K[:, x6, x7] r,   u = sat(F x_hat),

with the continuous design's G1, G2, G3 (Appendix A).  Same scaling and limits as the sampled
:class:`~flight_computer.law.ControlLaw`; no plant import.
"""

from __future__ import annotations

import numpy as np

from config.controller_schema import LawSettings
from flight_computer.design_result import ControllerDesign
from flight_computer.errors import DesignError
from flight_computer.observer import N_MEASURED
from flight_computer.signals import Command, Measurement, Setpoint, SignalScaling


class ContinuousController:
    """u = F x_hat with continuously integrated integrators and observer.

    Parameters
    ----------
    design : ControllerDesign
        A ``continuous`` design.
    settings : LawSettings
        Only ``measurement`` and ``limits`` are used (there is no sample time).
    """

    def __init__(self, design: ControllerDesign, settings: LawSettings) -> None:
        if design.mode != "continuous":
            raise DesignError("continuous controller: needs a continuous design, got discrete")
        self.design = design
        self.scaling = SignalScaling(
            design.trim_x, design.trim_u, design.scale, settings.measurement, settings.limits
        )
        self.observer_mode = settings.measurement == "observer"
        obs = design.observer
        f = np.asarray(design.F, dtype=float)
        if self.observer_mode:
            self._fz = f @ obs.T.T @ np.vstack([np.eye(N_MEASURED), obs.K])
            self._fw = f @ obs.T.T @ np.vstack([np.zeros((N_MEASURED, 2)), np.eye(2)])
        else:
            self._fz, self._fw = f, np.zeros((3, 0))
        self.n_states = 4 if self.observer_mode else 2

    def initial_state(self, measurement: Measurement | None = None) -> np.ndarray:
        """c at t = 0: zero integrators; observer started at trim (or measured) alpha, q."""
        c = np.zeros(self.n_states)
        if measurement is not None and self.observer_mode:
            z = np.concatenate([self.scaling.measurement_scaled(measurement), np.zeros(2)])
            alpha = 0.0 if measurement.alpha is None else measurement.alpha - self.scaling.trim_x[0]
            q = 0.0 if measurement.q is None else measurement.q - self.scaling.trim_x[3]
            c[2:] = np.array([alpha, q]) - self.design.observer.K @ z
        return c

    def _z(self, c: np.ndarray, measurement: Measurement) -> tuple[np.ndarray, np.ndarray]:
        m = self.scaling.measurement_scaled(measurement)
        return m, np.concatenate([m, c[:2]])

    def output(
        self, c: np.ndarray, measurement: Measurement, setpoint: Setpoint | None = None
    ) -> Command:
        """The command for state ``c`` and the current measurement (saturated, flagged)."""
        m, z = self._z(c, measurement)
        w = c[2:]
        u, sat = self.scaling.saturate(self._fz @ z + self._fw @ w)
        alpha_q = w + self.design.observer.K @ z if self.observer_mode else m[[0, 3]]
        estimate = w.copy() if self.observer_mode else None
        return self.scaling.command(u, sat, c[:2], estimate, alpha_q)

    def derivatives(
        self,
        c: np.ndarray,
        measurement: Measurement,
        setpoint: Setpoint | None = None,
        command: Command | None = None,
    ) -> np.ndarray:
        """dc/dt; the observer is driven by ``command`` (default: :meth:`output` now)."""
        m, z = self._z(c, measurement)
        r = self.scaling.setpoint_scaled(setpoint)
        dc = np.empty_like(c, dtype=float)
        dc[:2] = m[self.scaling.tracked_rows] - r
        if self.observer_mode:
            cmd = command if command is not None else self.output(c, measurement, setpoint)
            u = np.array([cmd.elevator_rad, cmd.flap_rad, cmd.throttle - self.scaling.trim_u[2]])
            obs = self.design.observer
            dc[2:] = obs.G1 @ c[2:] + obs.G2 @ z + obs.G3 @ u + obs.K[:, 3:5] @ r
        return dc
