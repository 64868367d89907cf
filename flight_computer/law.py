"""The sampled control law: one pure step per sample, no I/O, no plant import.

At sample k, with scaled deviations m (measurement), r (set point) and e = [V, theta] - r:

    i_k  = s + a_prev e_prev + a_cur e_k                 integrators used at k (x6, x7)
    z    = [m, i_k]                                      observer: y = [V, theta, H, x6, x7]
    u    = Fz z + Fw w                                   = F x_hat, x_hat = T^-1 [y; w + K y]
    u_c  = sat(u)                                        limits, saturation reported
    u_o  = u_c, or the previous u_c (delay_one_sample)   the returned command
    w   <- Phi w + Gy z + Gu u_o + Gr r                  observer, driven by the returned command
    s   <- s + b_prev e_prev + b_cur e_k,  e_prev <- e_k

(``full_state``: z = [alpha, V, theta, q, H, i_k] = x_s, Fz = F and there is no w.)
The integrator coefficients come from ``integrator_discretization``; Phi, Gy, Gu, Gr from
``observer_discretization`` applied to the continuous observer, or taken as they are from a
``discrete`` design.  :meth:`ControlLaw.linear_model` assembles the same matrices into the law's
linear state space, which the sampled-data analysis closes around the plant.  A fractional
computation delay tau is not applied here: the law reports it and the harness or node applies
the command tau after the sample.

A step fed a non-finite measurement or set point (NaN, inf, or values so large that the
arithmetic overflows) returns the last good command with ``held=True`` (trim before the first
good one), leaves the law's state as it was, and is counted in ``ControlLaw.held_steps``; every
other step is computed exactly as above.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import numpy as np

from bus.fastnew import fast_constructor
from config.controller_schema import LawSettings
from config.errors import ConfigError
from flight_computer.design_result import ControllerDesign
from flight_computer.discretize import discretize
from flight_computer.errors import DesignError
from flight_computer.law_kernel import GAIN_ORDER, law_sample, pack_gains
from flight_computer.observer import N_MEASURED
from flight_computer.signals import (
    CHANNELS,
    Command,
    LawState,
    Measurement,
    Setpoint,
    SignalScaling,
)

__all__ = [
    "CHANNELS", "Command", "ControlLaw", "LawSettings", "LawState", "LinearLaw", "Measurement",
    "Setpoint",
]  # fmt: skip

#: Slices of the packed law state (see :mod:`flight_computer.law_kernel`).
_S, _E, _U, _SAT, _W = slice(0, 2), slice(2, 4), slice(4, 7), 7, 8
#: Saturated channels by the kernel's bit mask.
_SATURATION_SETS = tuple(
    frozenset(name for i, name in enumerate(CHANNELS) if mask >> i & 1) for mask in range(8)
)
_NO_START = np.zeros(0)
_law_state = fast_constructor(LawState)
_command = fast_constructor(Command)

#: (a_prev, a_cur, b_prev, b_cur) as multiples of T for each integrator discretization.
_INTEGRATOR_COEFFICIENTS: dict[str, tuple[float, float, float, float]] = {
    "euler": (0.0, 0.0, 0.0, 1.0),
    "backward_euler": (0.0, 1.0, 0.0, 1.0),
    "trapezoid": (0.5, 0.5, 0.5, 0.5),
}


@dataclass(frozen=True)
class LinearLaw:
    """The law as a discrete linear system in physical deviations (no saturation, r = 0).

    ``xi[k+1] = A xi[k] + B m[k]``, ``u[k] = C xi[k] + D m[k]``; m = measured deviations from
    trim (3 or 5, physical units), u = command deviations [rad, rad, throttle].

    Attributes
    ----------
    A, B, C, D : ndarray
        (n, n), (n, nm), (3, n), (3, nm).
    state_names : tuple of str
        Names of xi's entries (scaled integrators, observer, stored error, held command).
    measured : tuple of int
        Plant-state indices [alpha, V, theta, q, H] of m's entries.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    measured: tuple[int, ...]


class ControlLaw:
    """LQR + integral action + reduced-order observer, sampled every T.

    Parameters
    ----------
    design : ControllerDesign
        Gains in scaled units and the trim point.
    settings : LawSettings
        ``controller.law`` (sample time, discretizations, delay, measurement mode, limits).

    Raises
    ------
    DesignError
        A ``discrete`` design made for a different T than ``settings.sample_time_s``.
    """

    def __init__(self, design: ControllerDesign, settings: LawSettings) -> None:
        self.design = design
        self.settings = settings
        t = settings.sample_time_s
        self.sample_time_s = t
        self.computation_delay_s = settings.computation_delay_s
        self.scaling = SignalScaling(
            design.trim_x, design.trim_u, design.scale, settings.measurement, settings.limits
        )
        self._observer_mode = settings.measurement == "observer"
        a_prev, a_cur, b_prev, b_cur = _INTEGRATOR_COEFFICIENTS[settings.integrator_discretization]
        self._a_prev, self._a_cur, self._b_prev, self._b_cur = (
            a_prev * t, a_cur * t, b_prev * t, b_cur * t,
        )  # fmt: skip
        self._tracked = self.scaling.tracked_rows
        f = np.asarray(design.F, dtype=float)
        if self._observer_mode:
            obs = design.observer
            xz = obs.T.T @ np.vstack([np.eye(N_MEASURED), obs.K])
            xw = obs.T.T @ np.vstack([np.zeros((N_MEASURED, 2)), np.eye(2)])
            self._fz, self._fw = f @ xz, f @ xw
            self._k = obs.K
            self._phi, self._gy, self._gu, self._gr = _observer_update(design, t, settings)
        else:
            self._fz, self._fw = f, np.zeros((3, 0))
        sc = self.scaling
        self._consts = np.concatenate([
            sc.m_trim, sc.m_scale, sc.r_trim, sc.r_scale, sc.u_low, sc.u_high, sc.int_scale,
            [sc.trim_x[0], sc.trim_x[3], sc.trim_u[2]],
            [self._a_prev, self._a_cur, self._b_prev, self._b_cur],
        ])  # fmt: skip
        self._one_sample = bool(settings.delay_one_sample)
        self._packed = pack_gains(self.gains())
        self._out = np.zeros(10)
        self.reset()
        self._warm_up()

    # ------------------------------------------------------------------ gains
    #: The precomputed matrices ``step`` uses: ``fz``, ``fw`` (u = fz z + fw w), and in
    #: observer mode ``k`` (K), ``phi``, ``gy``, ``gu``, ``gr`` (the discretized observer).
    GAIN_NAMES: tuple[str, ...] = GAIN_ORDER

    def gains(self) -> dict[str, np.ndarray]:
        """Copies of the step's gain matrices, by name (see :attr:`GAIN_NAMES`)."""
        return {
            name: np.array(getattr(self, f"_{name}"), dtype=float)
            for name in self.GAIN_NAMES
            if hasattr(self, f"_{name}")
        }

    def set_gains(self, gains: dict[str, np.ndarray]) -> None:
        """Replace gain matrices (a gain schedule); shapes must match the current ones."""
        current = self.gains()
        for name, value in gains.items():
            if name not in current:
                raise DesignError(f"control law: no gain {name!r}; it has {sorted(current)}")
            value = np.asarray(value, dtype=float)
            if value.shape != current[name].shape:
                raise DesignError(
                    f"control law: gain {name!r} must have shape {current[name].shape}, "
                    f"got {value.shape}"
                )
            setattr(self, f"_{name}", value)
        self._packed = pack_gains(self.gains())

    # ------------------------------------------------------------------ run time
    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) the kernel now, on scratch state, so that the
        first real sample of a real-time run does not pay for it."""
        gains, shapes = self._packed
        law_sample(
            self.scaling.m_trim.copy(), self.scaling.r_trim.copy(), gains, shapes, self._consts,
            self._state.copy(), self._observer_mode, self._one_sample, _NO_START,
            np.zeros_like(self._out),
        )  # fmt: skip

    def fresh_copy(self) -> ControlLaw:
        """A new law with these gains and settings, reset; no design work is repeated."""
        law = copy.copy(self)
        law._out = np.zeros_like(self._out)
        law.reset()
        return law

    def reset(self, measurement: Measurement | None = None) -> None:
        """Zero the integrators and the held command; start the observer at a measurement.

        The observer starts from z2_hat = (measurement.alpha, .q) if given, else from the trim
        alpha and q, at ``measurement`` or, without it, at the first :meth:`step`'s
        measurement (w2 = -K y there; w2 = 0 would make z2_hat = K y, a large false
        estimate for any y away from trim).
        """
        self._state = np.zeros(_W + (2 if self._observer_mode else 0))
        self._start_observer = self._observer_mode
        self._last_good: Command | None = None
        #: steps that returned the held command (non-finite input or overflow) since reset
        self.held_steps = 0
        if measurement is not None and self._observer_mode:
            m = self.scaling.measurement_scaled(measurement)
            z = np.concatenate([m, self._state[_S]])
            w = self._observer_start(measurement) - self._k @ z
            if np.isfinite(w).all():  # else start at the next good measurement
                self._state[_W:] = w
                self._start_observer = False

    def _observer_start(self, measurement: Measurement) -> np.ndarray:
        """z2_hat to start from: the measured alpha, q deviations if given, else trim (0)."""
        alpha = 0.0 if measurement.alpha is None else measurement.alpha - self.scaling.trim_x[0]
        q = 0.0 if measurement.q is None else measurement.q - self.scaling.trim_x[3]
        return np.array([alpha, q])

    def step(self, measurement: Measurement, setpoint: Setpoint | None = None) -> Command:
        """One sample: measurement and set point in, command out (and the state advanced).

        Parameters
        ----------
        measurement : Measurement
            Sensors at this sample (absolute physical units).
        setpoint : Setpoint, optional
            Absolute set points; ``None`` or a ``None`` field means trim.

        Returns
        -------
        Command
            Elevator and flap deviations from trim [rad], throttle absolute, saturation flags
            and the internal state; to be applied ``computation_delay_s`` after the sample.
            For a non-finite input, the last good command with ``held=True`` (module doc).
        """
        sc = self.scaling
        if self._observer_mode:
            values = np.array((measurement.V, measurement.theta, measurement.H))
        else:
            if measurement.alpha is None or measurement.q is None:
                raise ConfigError(
                    "controller.law.measurement = full_state needs Measurement.alpha and .q"
                )
            m = measurement
            values = np.array((m.alpha, m.V, m.theta, m.q, m.H), dtype=float)
        v_ref = th_ref = None
        if setpoint is not None:
            v_ref, th_ref = setpoint.V_ref, setpoint.theta_ref
        r_abs = np.array(
            (sc.r_trim[0] if v_ref is None else v_ref, sc.r_trim[1] if th_ref is None else th_ref),
            dtype=float,
        )
        start = self._observer_start(measurement) if self._start_observer else _NO_START
        out = self._out
        gains, shapes = self._packed
        if not law_sample(
            values, r_abs, gains, shapes, self._consts, self._state, self._observer_mode,
            self._one_sample, start, out,
        ):  # fmt: skip
            return self._hold()
        self._start_observer = False
        # (the generated constructors: a frozen dataclass's own __init__ costs microseconds)
        v = out.tolist()
        state = _law_state(v[4], v[5], out[8:10].copy() if self._observer_mode else None,
                           v[6], v[7])
        self._last_good = command = _command(v[0], v[1], v[2], _SATURATION_SETS[int(v[3])],
                                             state, False)
        return command

    def _hold(self) -> Command:
        """The last good (or trim) command, held: the kernel met a non-finite value and left
        the state as it was."""
        self.held_steps += 1
        last = self._last_good
        if last is None:
            w2 = self._state[_W:].copy() if self._observer_mode else None
            last = self.scaling.command(np.zeros(3), frozenset(), self._state[_S], w2, np.zeros(2))
        return replace(last, held=True)

    # ------------------------------------------------------------------ analysis
    def state_vector(self) -> np.ndarray:
        """The law's state xi (layout of :meth:`linear_model`), scaled units."""
        parts = [self._state[_S], self._state[_W:]]
        if self.settings.integrator_discretization == "trapezoid":
            parts.append(self._state[_E])
        if self.settings.delay_one_sample:
            parts.append(self._state[_U])
        return np.concatenate(parts)

    def set_state_vector(self, xi: np.ndarray) -> None:
        """Load a state xi (layout of :meth:`linear_model`); saturation memory is cleared and
        the observer is not re-started at the next step."""
        xi = np.asarray(xi, dtype=float)
        nw = self._state.size - _W
        self._state[_S], self._state[_W:] = xi[:2], xi[2 : 2 + nw]
        rest = xi[2 + nw :]
        if self.settings.integrator_discretization == "trapezoid":
            self._state[_E], rest = rest[:2], rest[2:]
        if self.settings.delay_one_sample:
            self._state[_U] = rest[:3]
        self._state[_SAT] = 0.0
        self._start_observer = False

    def linear_model(self) -> LinearLaw:
        """The step's linear state space (physical deviations in and out; see module doc)."""
        sc = self.scaling
        nm = sc.m_scale.size
        d_m = np.diag(1.0 / sc.m_scale)
        ce = np.zeros((2, nm))
        ce[[0, 1], self._tracked] = 1.0
        e_m = ce @ d_m  # e = e_m m
        nw = self._state.size - _W
        trapezoid = self.settings.integrator_discretization == "trapezoid"
        one_sample = self.settings.delay_one_sample
        names = ["x6/100", "x7"] + ["w_alpha", "w_q"][:nw]
        i_s, i_w = slice(0, 2), slice(2, 2 + nw)
        cursor = 2 + nw
        i_e = slice(cursor, cursor + 2 if trapezoid else cursor)
        cursor = i_e.stop
        i_u = slice(cursor, cursor + 3 if one_sample else cursor)
        n = i_u.stop
        names += ["e_V", "e_theta"] if trapezoid else []
        names += ["u_prev_" + c for c in CHANNELS] if one_sample else []
        # z = zm m + zx xi
        zm = np.vstack([d_m, self._a_cur * e_m])
        zx = np.zeros((nm + 2, n))
        zx[nm:, i_s] = np.eye(2)
        zx[nm:, i_e] = self._a_prev * np.eye(2)[:, : i_e.stop - i_e.start]
        # u_raw = um m + ux xi
        um, ux = self._fz @ zm, self._fz @ zx
        ux[:, i_w] += self._fw
        if one_sample:
            cm, cx = np.zeros((3, nm)), np.zeros((3, n))
            cx[:, i_u] = np.eye(3)
        else:
            cm, cx = um, ux
        a, b = np.zeros((n, n)), np.zeros((n, nm))
        a[i_s, i_s] = np.eye(2)
        a[i_s, i_e] = self._b_prev * np.eye(2)[:, : i_e.stop - i_e.start]
        b[i_s] = self._b_cur * e_m
        if nw:
            a[i_w] = self._gy @ zx + self._gu @ cx
            a[i_w, i_w] += self._phi
            b[i_w] = self._gy @ zm + self._gu @ cm
        if trapezoid:
            b[i_e] = e_m
        if one_sample:
            a[i_u], b[i_u] = ux, um
        return LinearLaw(
            A=a, B=b, C=cx, D=cm, state_names=tuple(names), measured=tuple(sc.measured)
        )


def _observer_update(design: ControllerDesign, t: float, settings: LawSettings):
    """(Phi, Gy, Gu, Gr) of the sampled observer update w <- Phi w + Gy z + Gu u + Gr r."""
    obs = design.observer
    k_ref = obs.K[:, 3:5]  # d w/dt gains + K[:, x6, x7] r from dx6/dt = V - V_ref
    if design.mode == "discrete":
        if design.sample_time_s is None or not np.isclose(design.sample_time_s, t):
            raise DesignError(
                f"control law: the discrete design was made for T = {design.sample_time_s} s, "
                f"but controller.law.sample_time_s = {t} s; redesign at the law's T"
            )
        return obs.G1, obs.G2, obs.G3, k_ref * t
    if obs.discrete:
        raise ConfigError("control law: a continuous design must carry a continuous observer")
    inputs = np.hstack([obs.G2, obs.G3, k_ref])
    phi, gamma = discretize(obs.G1, inputs, t, settings.observer_discretization)
    return phi, gamma[:, :N_MEASURED], gamma[:, N_MEASURED : N_MEASURED + 3], gamma[:, -2:]
