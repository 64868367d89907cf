"""Controller design: LQR with integral action on the scaled augmented model, and its observer.

Conventions (ERRATA 10-13): x = [alpha, V, theta, q, H, x6, x7] with x6 = int(V - Vref) dt,
x7 = int(theta - theta_ref) dt; scaled x_s = S^-1 x, S = diag(1, 100, 1, 1, 100, 100, 1);
u = [elevator, flap, throttle] deviations from trim (not scaled); the gain is F in
u = F x_s, F = -R^-1 B_s' P.  This module may linearize the plant; the law never imports it.
"""

from __future__ import annotations

import control
import numpy as np

from config.full_config import RigConfig
from flight_computer.design_result import ControllerDesign
from flight_computer.discretize import zoh
from flight_computer.errors import DesignError
from flight_computer.observer import partition
from flight_computer.observer_design import build_observer, placed_gain, riccati_gain
from plant_sim.linearize import DESIGN_SCALE, TRACKED_STATES, analytic_jacobians, design_model
from plant_sim.parameters import parameter_vector
from plant_sim.trim import trim

__all__ = ["ControllerDesign", "design_controller", "discrete_design_model", "lqr_gain"]


def check_stabilizable(a: np.ndarray, b: np.ndarray, discrete: bool = False) -> None:
    """PBH test: raise :class:`DesignError` if (A, B) has an uncontrollable mode.

    The message names each uncontrollable eigenvalue and whether it is unstable (then no
    feedback can stabilize the loop) or merely not placeable (section 3.1.1 requires a
    controllable model).
    """
    n = a.shape[0]
    eigenvalues = np.linalg.eigvals(a)
    scale = max(1.0, np.linalg.norm(a), np.linalg.norm(b))
    bad = []
    for lam in eigenvalues:
        pencil = np.hstack([lam * np.eye(n) - a, b])
        singular = np.linalg.svd(pencil, compute_uv=False)
        if singular[-1] < 1e-9 * scale:
            bad.append(lam)
    if bad:
        unstable = [lam for lam in bad if (abs(lam) >= 1.0 if discrete else lam.real >= 0.0)]
        values = np.round(np.array(bad), 4).tolist()
        what = "cannot be stabilized" if unstable else "is not controllable"
        raise DesignError(
            f"LQR design: the augmented model {what}: uncontrollable mode(s) {values} "
            f"(rank of [lambda I - A, B] < {n}); check that each control reaches the states "
            "(aircraft coefficients such as Cme, Clf, Cmf, Cpnt) and that V and theta can be "
            "tracked"
        )


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, discrete: bool = False):
    """``(F, closed-loop poles)`` of the (d)LQR, u = F x; refuses uncontrollable models."""
    check_stabilizable(a, b, discrete)
    solver = control.dlqr if discrete else control.lqr
    try:
        gain, _, poles = solver(a, b, q, r)
    except Exception as exc:  # noqa: BLE001 - slycot/scipy raise various types
        raise DesignError(f"LQR design: Riccati solver failed: {exc}") from None
    poles = np.asarray(poles)
    unstable = np.any(np.abs(poles) >= 1.0) if discrete else np.any(poles.real >= 0.0)
    if unstable:
        raise DesignError(f"LQR design: closed loop not stable, poles {np.round(poles, 4)}")
    return -np.asarray(gain), poles


def discrete_design_model(a_s: np.ndarray, b_s: np.ndarray, t: float):
    """ZOH of the scaled 5-state plant at T, augmented with forward-Euler integrators.

    x6_s[k+1] = x6_s[k] + T V_s[k], x7[k+1] = x7[k] + T theta[k] - exactly what the law's
    ``integrator_discretization: euler`` computes.  Returns (Ad 7x7, Bd 7x3).
    """
    phi, gamma = zoh(a_s[:5, :5], b_s[:5], t)
    ad = np.eye(7)
    ad[:5, :5] = phi
    for row, state in enumerate(TRACKED_STATES):
        ad[5 + row, state] = t
    bd = np.zeros((7, 3))
    bd[:5] = gamma
    return ad, bd


def _observer_gain(cfg: RigConfig, a: np.ndarray, b: np.ndarray, t: float | None) -> np.ndarray:
    """K (2x5) per ``controller.observer.gain`` for the model (A, B) (discrete if ``t``)."""
    obs = cfg.controller.observer
    parts = partition(a, b)
    if t is None:
        if obs.gain == "thesis":
            return np.array(obs.thesis_K, dtype=float)
        if obs.gain == "riccati":
            return riccati_gain(parts["A22"], parts["A12"], obs.riccati_Q_diag, obs.riccati_R_diag)
        return placed_gain(parts["A22"], parts["A12"], obs.poles)
    if obs.gain == "riccati":
        return riccati_gain(
            parts["A22"], parts["A12"], obs.riccati_Q_diag, obs.riccati_R_diag, discrete=True
        )
    if obs.gain == "thesis":
        continuous = partition(*_continuous_model(cfg))
        k = np.array(obs.thesis_K, dtype=float)
        s_poles = np.linalg.eigvals(continuous["A22"] - k @ continuous["A12"])
    else:
        s_poles = np.asarray(obs.poles, dtype=float)
    return placed_gain(parts["A22"], parts["A12"], np.exp(s_poles * t))


def _trim_and_params(cfg: RigConfig):
    point = trim(cfg.aircraft, cfg.flight_condition)
    return point, parameter_vector(cfg.aircraft)


def _continuous_model(cfg: RigConfig):
    point, params = _trim_and_params(cfg)
    return design_model(point.x, point.u, params, augmented=True, scaled=True)


def design_controller(cfg: RigConfig, sample_time_s: float | None = None) -> ControllerDesign:
    """Design the LQR + integral action + reduced-order observer of ``cfg.controller``.

    Parameters
    ----------
    cfg : RigConfig
        Aircraft, flight condition (the trim to linearize at) and ``controller`` settings.
    sample_time_s : float, optional
        T for the ``discrete`` mode [s] (default ``controller.law.sample_time_s``); the
        continuous design ignores it.

    Returns
    -------
    ControllerDesign

    Raises
    ------
    DesignError
        Uncontrollable or unstabilizable model, unobservable (A22, A12), or unstable observer.
    """
    ctl = cfg.controller
    point, params = _trim_and_params(cfg)
    a_s, b_s = design_model(point.x, point.u, params, augmented=True, scaled=True)
    if ctl.operating_point is not None:
        point = trim(cfg.aircraft, ctl.operating_point)
    a_plant, b_plant = analytic_jacobians(point.x, point.u, params)
    q = np.diag(np.asarray(ctl.weights.Q_sqrt_diag, dtype=float) ** 2)
    r = np.diag(np.asarray(ctl.weights.R_diag, dtype=float))
    if ctl.design == "continuous":
        t = None
        a_d, b_d = a_s, b_s
    else:
        t = float(sample_time_s if sample_time_s is not None else ctl.law.sample_time_s)
        if t <= 0:
            raise DesignError(f"discrete design: sample time must be > 0 s, got {t}")
        a_d, b_d = discrete_design_model(a_s, b_s, t)
    f, poles = lqr_gain(a_d, b_d, q, r, discrete=t is not None)
    gain = _observer_gain(cfg, a_d, b_d, t)
    observer = build_observer(a_d, b_d, gain, discrete=t is not None, sample_time_s=t)
    arrays = {
        "F": f, "A_s": a_s, "B_s": b_s, "A_design": a_d, "B_design": b_d, "Q": q, "R": r,
        "closed_loop_poles": poles, "scale": DESIGN_SCALE.copy(), "trim_x": point.x.copy(),
        "trim_u": point.u.copy(), "A_plant": np.asarray(a_plant, dtype=float),
        "B_plant": np.asarray(b_plant, dtype=float),
    }  # fmt: skip
    for value in arrays.values():
        value.setflags(write=False)
    return ControllerDesign(mode=ctl.design, sample_time_s=t, observer=observer, **arrays)
