"""Sampled-data stability on the linear model: rho(T) and the predicted critical sample time.

The closed loop at sample times k T, with the 5-state physical linearization at trim,

    x[k+1]  = Phi x[k] + Gamma0 u[k] + Gamma1 u[k-1]      plant, ZOH, command late by tau
    xi[k+1] = A_l xi[k] + B_l m[k],  u[k] = C_l xi[k] + D_l m[k],  m[k] = x[k][measured]

where (A_l, B_l, C_l, D_l) is :meth:`ControlLaw.linear_model` of the very law object that the
harnesses run (so prediction and implementation cannot drift apart), and Gamma0, Gamma1 are
the standard delayed-input ZOH terms (``u[k-1]`` is an extra state when tau > 0).  A whole-sample
delay is inside the law.  Saturation is ignored (small-signal stability).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from config.full_config import RigConfig
from flight_computer.discretize import zoh_delayed
from flight_computer.errors import DesignError
from flight_computer.factory import law_settings
from flight_computer.law import ControlLaw
from flight_computer.lqr_design import design_controller


def closed_loop_matrix(law: ControlLaw) -> np.ndarray:
    """The closed loop's transition matrix over one sample (state [x, u_prev?, xi]).

    Parameters
    ----------
    law : ControlLaw
        Supplies T, tau, the design's physical plant (A_plant, B_plant) and its own linear
        model.

    Returns
    -------
    ndarray (5 + 3 [if tau > 0] + n_law, same)
    """
    design = law.design
    t, tau = law.sample_time_s, law.computation_delay_s
    phi, gamma0, gamma1 = zoh_delayed(design.A_plant, design.B_plant, t, tau)
    lin = law.linear_model()
    cm = np.eye(5)[list(lin.measured)]
    n_law = lin.A.shape[0]
    delayed = tau > 0.0
    nu = 3 if delayed else 0
    n = 5 + nu + n_law
    ix, iu, il = slice(0, 5), slice(5, 5 + nu), slice(5 + nu, n)
    u_x, u_l = lin.D @ cm, lin.C  # u[k] = u_x x + u_l xi
    big = np.zeros((n, n))
    big[ix, ix] = phi + gamma0 @ u_x
    big[ix, il] = gamma0 @ u_l
    if delayed:
        big[ix, iu] = gamma1
        big[iu, ix] = u_x
        big[iu, il] = u_l
    big[il, ix] = lin.B @ cm
    big[il, il] = lin.A
    return big


class _LawAtT:
    """Builds the configured law at any T; the continuous design is made only once."""

    def __init__(self, cfg: RigConfig) -> None:
        self.cfg = cfg
        self._design = design_controller(cfg) if cfg.controller.design == "continuous" else None

    def __call__(self, t: float) -> ControlLaw:
        settings = law_settings(self.cfg, t)
        design = self._design if self._design is not None else design_controller(self.cfg, t)
        return ControlLaw(design, settings)


def _dominant(law: ControlLaw) -> complex:
    eigenvalues = np.linalg.eigvals(closed_loop_matrix(law))
    return complex(eigenvalues[np.argmax(np.abs(eigenvalues))])


def spectral_radius(cfg: RigConfig, T: float) -> float:  # noqa: N803 - the thesis's T
    """rho of the sampled closed loop at sample time ``T`` [s] (< 1: stable)."""
    return float(abs(_dominant(_LawAtT(cfg)(T))))


def configuration(cfg: RigConfig) -> dict[str, Any]:
    """The settings that decide rho(T), for ``rig predict``'s ``configuration`` field."""
    ctl = cfg.controller
    law = ctl.law
    return {
        "design": ctl.design,
        "measurement": law.measurement,
        "observer_gain": ctl.observer.gain,
        "observer_discretization": law.observer_discretization,
        "integrator_discretization": law.integrator_discretization,
        "computation_delay_s": law.computation_delay_s,
        "delay_one_sample": law.delay_one_sample,
        "T_min": ctl.analysis.T_min,
        "T_max": ctl.analysis.T_max,
        "points": ctl.analysis.points,
        "tolerance_s": ctl.analysis.tolerance_s,
        "flight_condition": cfg.flight_condition.model_dump(),
    }


def predict_critical_T(  # noqa: N802 - the thesis's T
    cfg: RigConfig,
    T_max: float | None = None,  # noqa: N803
    T_min: float | None = None,  # noqa: N803
    points: int | None = None,
) -> dict[str, Any]:
    """Scan rho(T) and bisect the first crossing of rho = 1.

    Parameters
    ----------
    cfg : RigConfig
        The configuration to analyse (design mode, law settings, flight condition ...).
    T_max, T_min, points : optional
        Scan range [s] and grid size; defaults from ``controller.analysis``.  Sample times
        not above the computation delay tau are skipped.

    Returns
    -------
    dict
        ``critical_T`` (float [s], bisected to ``controller.analysis.tolerance_s``, or
        ``None`` if rho < 1 over the whole scan), ``curve`` ([[T, rho], ...]),
        ``configuration`` (:func:`configuration`), ``crossing`` (the dominant eigenvalue at the
        bracket's unstable end: ``eigenvalue`` [re, im], ``angle_rad``, ``frequency_hz`` =
        angle / (2 pi T), ``T_unstable``; or ``None``) and ``unstable_from_T_min`` (True
        when rho >= 1 already at the first grid point, so the crossing lies below the scan).
    """
    an = cfg.controller.analysis
    t_max = float(an.T_max if T_max is None else T_max)
    t_min = float(an.T_min if T_min is None else T_min)
    n = int(an.points if points is None else points)
    tau = cfg.controller.law.computation_delay_s
    if not t_min < t_max:
        raise DesignError(f"predict: need T_min < T_max, got {t_min} and {t_max}")
    law_at = _LawAtT(cfg)
    grid = [float(t) for t in np.linspace(t_min, t_max, n) if t > tau]
    curve: list[list[float]] = []
    critical, crossing, below = None, None, False
    for t in grid:
        rho = abs(_dominant(law_at(t)))
        curve.append([t, float(rho)])
        if critical is None and not below and rho >= 1.0:
            if len(curve) == 1:
                below = True
                continue
            critical, first_unstable = _bisect(law_at, curve[-2][0], t, an.tolerance_s)
    if critical is not None:
        lam = _dominant(law_at(first_unstable))
        angle = float(abs(np.angle(lam)))
        crossing = {
            "eigenvalue": [lam.real, lam.imag],
            "angle_rad": angle,
            "frequency_hz": angle / (2.0 * np.pi * first_unstable),
            "T_unstable": first_unstable,
        }
    return {
        "critical_T": critical,
        "curve": curve,
        "configuration": configuration(cfg),
        "crossing": crossing,
        "unstable_from_T_min": below,
    }


def _bisect(
    law_at: _LawAtT, stable: float, unstable: float, tolerance: float
) -> tuple[float, float]:
    """Bracket the first rho = 1 crossing to ``tolerance``: (midpoint, unstable end)."""
    while unstable - stable > tolerance:
        middle = 0.5 * (stable + unstable)
        if abs(_dominant(law_at(middle))) >= 1.0:
            unstable = middle
        else:
            stable = middle
    return 0.5 * (stable + unstable), unstable
