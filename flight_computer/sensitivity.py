"""Trajectory sensitivity (thesis chapter 4): eqs. 4.1 and 4.2 beside the linearized closed loop.

The linearized closed loop about the controller's trim, in the scaled design units (ERRATA 10),
with the plant's matrices depending on a model parameter p and the controller fixed::

    state feedback:  x' = A(p) x + B(p) u + f_p,          u = F x
    with observer:   x' = A(p) x + B(p) u + f_p,          u = Fz y + Fw w,  y = C x
                     w' = G1 w + G2 y + G3 u + K_r r

(x = [alpha, V, theta, q, H, x6, x7] scaled, w = the observer's w2, C = the first five rows of
section 3.2's T, Fz = F T' [I; K], Fw = F T' [0; I]).  Collect z = [x, w] so z' = M(p) z + c.
Differentiating with respect to p with F, T, K fixed gives the sensitivity s = dz/dp::

    s' = M s + (dM/dp) z + df/dp

Its x-rows are eq. 4.1 (dx'/dp = A' dx/dp + (dA/dp + dB/dp F) x with A' = A + B F) and, with
the observer, its w-rows are eq. 4.2 (dw2'/dp = G1 dw2/dp + G2 dy/dp + G3 du/dp [+ dG/dp terms
when the observer is redesigned with p]).  ``df/dp`` is the derivative of ``f(x0, u0, p)`` at
the trim: a plant-only shift moves the equilibrium, so the nonlinear aircraft started at the
nominal trim is pushed by it (the thesis's linear-only eq. 4.1 leaves it out; ``trim_forcing``).
dA/dp, dB/dp and df/dp come from a complex step through the analytic linearization
(:func:`plant_sim.linearize.analytic_jacobians`), exact to rounding.  The pair (z, s) is
integrated exactly (matrix exponential of the block system, constant inputs).  Results are
reported in physical units and normalized as p dx/dp (a fractional change dp/p = e moves the
trajectory by about e times it, section 4.2).  Saturation is ignored (small signal).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from config.full_config import RigConfig
from config.scenario_catalog import Scenario, controller_config
from flight_computer.design_result import ControllerDesign
from flight_computer.lqr_design import design_controller
from flight_computer.observer import N_MEASURED
from flight_computer.observer_design import build_observer
from plant_sim.linearize import DESIGN_SCALE, analytic_jacobians, augment, scale
from plant_sim.model import derivatives
from plant_sim.parameters import parameter_index, parameter_vector
from plant_sim.trim import trim

__all__ = [
    "SensitivityResult", "closed_loop_system", "parameter_derivatives", "trajectory_sensitivity",
]  # fmt: skip

#: Imaginary step of the complex-step derivative (relative to max(1, |p|)).
COMPLEX_STEP = 1e-30


@dataclass(frozen=True)
class SensitivityResult:
    """A linearized closed-loop response and its normalized sensitivity to one parameter.

    Attributes
    ----------
    parameter : str
        Model parameter name (:data:`plant_sim.parameters.PARAMETER_NAMES`).
    value : float
        Its nominal value p.
    observer : bool
        With the reduced-order observer (eq. 4.2) or full state feedback (eq. 4.1).
    t : ndarray (N,)
        Times [s].
    states : ndarray (N, 5)
        Linearized response, deviations of [alpha, V, theta, q, H] from trim (rad, ft/s, rad,
        rad/s, ft).
    sensitivity : ndarray (N, 5)
        p dx/dp of the same states (same units).
    controls, control_sensitivity : ndarray (N, 3)
        Control deviations u (rad, rad, throttle) and p du/dp.
    """

    parameter: str
    value: float
    observer: bool
    t: np.ndarray
    states: np.ndarray
    sensitivity: np.ndarray
    controls: np.ndarray
    control_sensitivity: np.ndarray

    def predicted_change(self, fraction: float) -> np.ndarray:
        """First-order change of the states (N, 5) for a shift dp = ``fraction`` * p."""
        return fraction * self.sensitivity

    def at(self, time_s: float) -> np.ndarray:
        """p dx/dp (5,) interpolated at ``time_s``."""
        return np.array([np.interp(time_s, self.t, col) for col in self.sensitivity.T])


def parameter_derivatives(x, u, params, name: str):
    """``(dA/dp, dB/dp, df/dp)`` of the 5-state plant at ``(x, u)`` by a complex step in ``name``.

    Parameters
    ----------
    x : array (5,), u : array (3,)
        Absolute state and controls (physical units).
    params : array
        Parameter vector.
    name : str
        Parameter to differentiate with respect to.

    Returns
    -------
    (ndarray (5, 5), ndarray (5, 3), ndarray (5,))
        Physical units per unit of the parameter.
    """
    p, h = _complex_step(params, name)
    a, b = analytic_jacobians(x, u, p)
    f = derivatives(x, u, p)
    return a.imag / h, b.imag / h, f.imag / h


def _complex_step(params, name: str) -> tuple[np.ndarray, float]:
    index = parameter_index(name)
    p = np.asarray(params, dtype=complex).copy()
    h = COMPLEX_STEP * max(1.0, abs(p[index].real))
    p[index] += 1j * h
    return p, h


def closed_loop_system(
    design: ControllerDesign, a_s, b_s, observer: bool, observer_knows_plant: bool = False
) -> np.ndarray:
    """The matrix M of z' = M z (see module doc) for the scaled augmented plant (a_s, b_s).

    Parameters
    ----------
    design : ControllerDesign
        A continuous design (F, observer K, G1, G2, G3, T).
    a_s, b_s : ndarray (7, 7), (7, 3)
        Scaled augmented plant model; may be complex (complex step).
    observer : bool
        Close the loop through the observer (z = [x, w], 9 states) or on x (7 states).
    observer_knows_plant : bool
        Rebuild G1, G2, G3 from (a_s, b_s) with the design's K (the thesis's eq. 4.2 terms in
        dG/dp); ``False`` keeps the design's observer, as a plant-only shift does.
    """
    if not observer:
        return a_s + b_s @ _control_map(design, observer)
    obs = design.observer
    if observer_knows_plant:
        with warnings.catch_warnings():  # its observability check looks at the real part only
            warnings.simplefilter("ignore", np.exceptions.ComplexWarning)
            rebuilt = build_observer(a_s, b_s, obs.K)  # G1, G2, G3: plain (complex-safe) algebra
        g1, g2, g3 = rebuilt.G1, rebuilt.G2, rebuilt.G3
    else:
        g1, g2, g3 = obs.G1, obs.G2, obs.G3
    c = obs.T[:N_MEASURED]
    open_loop = np.block([[a_s, np.zeros((7, 2))], [g2 @ c, g1]])
    return open_loop + np.vstack([b_s, g3]) @ _control_map(design, observer)


def _observer_feedback(design: ControllerDesign) -> tuple[np.ndarray, np.ndarray]:
    """(Fz, Fw): u = Fz y + Fw w with x_hat = T' [y; w + K y] (as the law computes it)."""
    obs = design.observer
    f = np.asarray(design.F, dtype=float)
    fz = f @ obs.T.T @ np.vstack([np.eye(N_MEASURED), obs.K])
    fw = f @ obs.T.T @ np.vstack([np.zeros((N_MEASURED, 2)), np.eye(2)])
    return fz, fw


def _scaled_plant(x, u, params):
    return scale(*augment(*analytic_jacobians(x, u, params)))


def _control_map(design: ControllerDesign, observer: bool) -> np.ndarray:
    """u = U z: (3, 9) with the observer, (3, 7) without."""
    f = np.asarray(design.F, dtype=float)
    if not observer:
        return f
    fz, fw = _observer_feedback(design)
    c = design.observer.T[:N_MEASURED]
    return np.hstack([fz @ c, fw])


def trajectory_sensitivity(
    cfg: RigConfig,
    scenario: Scenario,
    parameter: str,
    duration_s: float | None = None,
    dt_s: float = 0.01,
    observer: bool | None = None,
    observer_start: str = "truth",
    trim_forcing: bool = True,
    observer_knows_plant: bool = False,
) -> SensitivityResult:
    """Integrate the linearized closed loop of ``scenario`` and its sensitivity to ``parameter``.

    Parameters
    ----------
    cfg : RigConfig
        Base config; the scenario's controller config gives the design and trim.  The scenario's
        plant-only overrides are *not* applied: the sensitivity is taken at the nominal plant.
    scenario : Scenario
        Initial offset, disturbance and set-point change drive the response.
    parameter : str
        Model parameter name (``"Xcg"``, ``"rho"``, ...).
    duration_s : float, optional
        Default: the scenario's duration.
    dt_s : float
        Output interval [s] (the integration is exact at these instants).
    observer : bool, optional
        Default: ``controller.law.measurement == "observer"``.
    observer_start : {"truth", "trim"}
        Observer at t = 0: estimate equal to the true alpha and q (the continuous reference
        :func:`scripts.offline.harness.simulate_continuous`) or to their trim values (w2 = -K y, the
        sampled law's start); the same when the initial offset leaves alpha and q at trim.
    trim_forcing : bool
        Include df/dp at trim (the nonlinear plant's equilibrium shift); ``False`` is the
        thesis's eq. 4.1 on a linear system whose matrices alone change.
    observer_knows_plant : bool
        Include the dG/dp terms of eq. 4.2 (observer redesigned with p).

    Returns
    -------
    SensitivityResult
    """
    ctrl = controller_config(cfg, scenario)
    design = design_controller(
        ctrl.model_copy(
            update={"controller": ctrl.controller.model_copy(update={"design": "continuous"})}
        )
    )
    if observer is None:
        observer = ctrl.controller.law.measurement == "observer"
    point = trim(ctrl.aircraft, ctrl.flight_condition)
    params = parameter_vector(ctrl.aircraft)
    a_s, b_s = _scaled_plant(point.x, point.u, params)
    p_c, h = _complex_step(params, parameter)
    a_c, b_c = _scaled_plant(point.x, point.u, p_c)
    m = closed_loop_system(design, a_s, b_s, observer, observer_knows_plant).real
    dm = closed_loop_system(design, a_c, b_c, observer, observer_knows_plant).imag / h
    n = m.shape[0]
    s5 = DESIGN_SCALE[:5]
    forcing = np.zeros(n)
    forcing[:5] = np.array(scenario.disturbance.as_list()) / s5
    r = np.array([scenario.setpoint_offset.V / DESIGN_SCALE[1], scenario.setpoint_offset.theta])
    forcing[5:7] -= r
    if observer:
        forcing[7:9] += design.observer.K[:, 3:5] @ r
    p_forcing = np.zeros(n)
    if trim_forcing:
        p_forcing[:5] = derivatives(point.x, point.u, p_c).imag / h / s5
    z0 = np.zeros(n)
    z0[:5] = np.array(scenario.initial_offset.as_list()) / s5
    if observer:
        obs = design.observer
        estimate = z0[[0, 3]] if observer_start == "truth" else np.zeros(2)
        z0[7:9] = estimate - obs.K @ (obs.T[:N_MEASURED] @ z0[:7])
    block = np.zeros((2 * n + 1, 2 * n + 1))
    block[:n, :n] = m
    block[:n, -1] = forcing
    block[n : 2 * n, :n] = dm
    block[n : 2 * n, n : 2 * n] = m
    block[n : 2 * n, -1] = p_forcing
    step = expm(block * dt_s)
    count = round((duration_s or scenario.duration_s) / dt_s) + 1
    history = np.empty((count, 2 * n + 1))
    history[0] = np.concatenate([z0, np.zeros(n), [1.0]])
    for k in range(1, count):
        history[k] = step @ history[k - 1]
    p = float(params[parameter_index(parameter)])
    u_map = _control_map(design, observer)
    z, s = history[:, :n], history[:, n : 2 * n]
    return SensitivityResult(
        parameter=parameter, value=p, observer=observer, t=np.arange(count) * dt_s,
        states=z[:, :5] * s5, sensitivity=p * s[:, :5] * s5, controls=z @ u_map.T,
        control_sensitivity=p * s @ u_map.T,
    )  # fmt: skip
