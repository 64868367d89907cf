"""The result of a controller design: plain arrays, no plant import (the law depends on it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flight_computer.observer import ReducedObserver

#: Names of the scaled augmented states (design units, ERRATA 10).
STATE_NAMES: tuple[str, ...] = ("alpha", "V/100", "theta", "q", "H/100", "x6/100", "x7")
#: Names of the controls (deviations from trim).
INPUT_NAMES: tuple[str, ...] = ("elevator", "flap", "throttle")
#: Names of the observer's y = z1 (scaled).
OUTPUT_NAMES: tuple[str, ...] = ("V/100", "theta", "H/100", "x6/100", "x7")


@dataclass(frozen=True)
class ControllerDesign:
    """A finished design; every matrix in scaled design units unless named physical.

    Attributes
    ----------
    mode : {"continuous", "discrete"}
    sample_time_s : float or None
        T the design was made for (``discrete``); ``None`` for the continuous design.
    F : ndarray (3, 7)
        Gain, u_dev = F x_s (Appendix D's FR for the continuous design).
    A_s, B_s : ndarray (7, 7), (7, 3)
        Continuous scaled augmented model at trim (Appendix D's A, B).
    A_design, B_design : ndarray (7, 7), (7, 3)
        The model F was computed on: ``A_s, B_s`` (continuous) or the ZOH-discretized plant
        with forward-Euler integrators at T (discrete).
    Q, R : ndarray (7, 7), (3, 3)
        LQR weights.
    closed_loop_poles : ndarray (7,), complex
        eig(A_design + B_design F): [1/s] continuous, z-plane discrete.
    observer : ReducedObserver
        Reduced-order observer (continuous, or discrete at T).
    scale : ndarray (7,)
        S's diagonal (x_physical_dev = scale * x_s).
    trim_x : ndarray (5,)
        Trim state [alpha rad, V ft/s, theta rad, q rad/s, H ft].
    trim_u : ndarray (3,)
        Trim controls, absolute [elevator rad, flap rad, throttle 0..1].
    A_plant, B_plant : ndarray (5, 5), (5, 3)
        Physical (unscaled) 5-state linearization at trim, for sampled-data analysis.
    """

    mode: str
    sample_time_s: float | None
    F: np.ndarray
    A_s: np.ndarray
    B_s: np.ndarray
    A_design: np.ndarray
    B_design: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    closed_loop_poles: np.ndarray
    observer: ReducedObserver
    scale: np.ndarray
    trim_x: np.ndarray
    trim_u: np.ndarray
    A_plant: np.ndarray
    B_plant: np.ndarray


def design_to_dict(design: ControllerDesign) -> dict:
    """A JSON-ready dict of ``design`` (complex poles as [re, im] pairs), for a plant-free node.

    :func:`design_from_dict` rebuilds the identical design, so a process that must not import
    the plant can run a law designed elsewhere.
    """

    def plain(name, value):
        if name in ("poles", "closed_loop_poles"):
            return [[float(v.real), float(v.imag)] for v in np.asarray(value, dtype=complex)]
        return value.tolist() if isinstance(value, np.ndarray) else value

    out = {name: plain(name, getattr(design, name)) for name in design.__dataclass_fields__}
    obs = design.observer
    out["observer"] = {name: plain(name, getattr(obs, name)) for name in obs.__dataclass_fields__}
    return out


def design_from_dict(data: dict) -> ControllerDesign:
    """Inverse of :func:`design_to_dict` (arrays read-only, poles complex)."""

    def array(value, complex_pairs: bool = False):
        a = np.asarray(value, dtype=float)
        if complex_pairs:
            a = a[:, 0] + 1j * a[:, 1]
        a.setflags(write=False)
        return a

    poles = {"poles", "closed_loop_poles"}
    obs_data = data["observer"]
    obs = ReducedObserver(**{
        k: (v if k in ("discrete", "sample_time_s") else array(v, k in poles))
        for k, v in obs_data.items()
    })  # fmt: skip
    fields = {
        k: (v if k in ("mode", "sample_time_s") else array(v, k in poles))
        for k, v in data.items() if k != "observer"
    }  # fmt: skip
    return ControllerDesign(observer=obs, **fields)
