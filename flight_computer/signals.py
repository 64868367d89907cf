"""The law's inputs and outputs in physical units, and their conversion to design units.

The law works internally on deviations from trim in the scaled design units (ERRATA 10);
nothing outside the flight computer sees scaled units.  This module holds that conversion once,
for the sampled :class:`~flight_computer.law.ControlLaw` and the
:class:`~flight_computer.continuous.ContinuousController` alike.  No plant import.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from config.controller_schema import LawLimits
from config.errors import ConfigError

#: Command channel names: the signals of the bus's ``controls`` frame.
CHANNELS: tuple[str, ...] = ("elevator_rad", "flap_rad", "throttle")
#: Plant-state indices [alpha, V, theta, q, H] measured in each mode.
MEASURED_STATES: dict[str, tuple[int, ...]] = {
    "observer": (1, 2, 4),
    "full_state": (0, 1, 2, 3, 4),
}
#: Plant-state indices tracked by the integrators x6, x7 (V, theta).
TRACKED = (1, 2)


@dataclass(frozen=True)
class Measurement:
    """Sensors at one sample, absolute physical values.

    Attributes
    ----------
    V : float
        Airspeed [ft/s].
    theta : float
        Pitch angle [rad].
    H : float
        Altitude [ft].
    alpha, q : float or None
        Angle of attack [rad] and pitch rate [rad/s]; needed only in ``full_state`` mode.
    """

    V: float
    theta: float
    H: float
    alpha: float | None = None
    q: float | None = None


@dataclass(frozen=True)
class Setpoint:
    """Set points, absolute physical values; ``None`` means the trim value.

    Attributes
    ----------
    V_ref : float or None
        Airspeed set point [ft/s].
    theta_ref : float or None
        Pitch-angle set point [rad].
    """

    V_ref: float | None = None
    theta_ref: float | None = None


@dataclass(frozen=True, slots=True)
class LawState:
    """The controller's internal state at the sample that produced a command.

    Attributes
    ----------
    x6 : float
        int(V - V_ref) dt as used for this command [ft].
    x7 : float
        int(theta - theta_ref) dt as used for this command [rad s].
    w2 : ndarray (2,) or None
        Observer state w2 = z2_hat - K y (scaled units) before this sample's update;
        ``None`` in ``full_state`` mode.
    alpha_hat : float
        Estimated (or, in ``full_state``, measured) angle of attack [rad], absolute.
    q_hat : float
        Estimated (or measured) pitch rate [rad/s], absolute.
    """

    x6: float
    x7: float
    w2: np.ndarray | None
    alpha_hat: float
    q_hat: float


@dataclass(frozen=True, slots=True)
class Command:
    """The surface commands: exactly the bus's ``controls`` frame signals.

    Attributes
    ----------
    elevator_rad : float
        Elevator deviation from trim [rad].
    flap_rad : float
        Flap deviation from trim [rad].
    throttle : float
        Throttle, absolute [0..1].
    saturated : frozenset of str
        Channels (names of :data:`CHANNELS`) clipped at a limit in this command.
    state : LawState
        The law's internal state behind this command.
    held : bool
        The law was fed a non-finite input (or overflowed) at this sample: this is its last
        good command, repeated, and its state did not advance.
    """

    elevator_rad: float
    flap_rad: float
    throttle: float
    saturated: frozenset[str]
    state: LawState
    held: bool = False


class SignalScaling:
    """Physical <-> design-unit conversion and saturation of one design and law setting.

    Parameters
    ----------
    trim_x : array (5,)
        Trim state [alpha, V, theta, q, H] (physical, absolute).
    trim_u : array (3,)
        Trim controls, absolute.
    scale : array (7,)
        Design scaling S's diagonal.
    measurement : {"observer", "full_state"}
    limits : LawLimits
        Elevator and flap deviation limits [rad], throttle absolute [0..1].
    """

    def __init__(self, trim_x, trim_u, scale, measurement: str, limits: LawLimits) -> None:
        self.mode = measurement
        self.trim_x = np.asarray(trim_x, dtype=float)
        self.trim_u = np.asarray(trim_u, dtype=float)
        self.scale = np.asarray(scale, dtype=float)
        idx = list(MEASURED_STATES[measurement])
        self.measured = idx
        self.m_trim = self.trim_x[idx]
        self.m_scale = self.scale[idx]
        self.r_trim = self.trim_x[list(TRACKED)]
        self.r_scale = self.scale[list(TRACKED)]
        #: rows of the scaled measurement vector that the integrators track (V, theta)
        self.tracked_rows = [idx.index(i) for i in TRACKED]
        self.int_scale = self.scale[5:7]
        self.u_low = np.array(
            [limits.elevator_dev_rad[0], limits.flap_dev_rad[0], limits.throttle[0] - trim_u[2]]
        )
        self.u_high = np.array(
            [limits.elevator_dev_rad[1], limits.flap_dev_rad[1], limits.throttle[1] - trim_u[2]]
        )

    def measurement_scaled(self, m: Measurement) -> np.ndarray:
        """Scaled deviations: (3,) [V, theta, H] or (5,) [alpha, V, theta, q, H]."""
        if self.mode == "full_state":
            if m.alpha is None or m.q is None:
                raise ConfigError(
                    "controller.law.measurement = full_state needs Measurement.alpha and .q"
                )
            values = (m.alpha, m.V, m.theta, m.q, m.H)
        else:
            values = (m.V, m.theta, m.H)
        return (np.array(values, dtype=float) - self.m_trim) / self.m_scale

    def setpoint_scaled(self, s: Setpoint | None) -> np.ndarray:
        """Scaled set-point deviations (2,) [V_ref - V_trim, theta_ref - theta_trim]."""
        if s is None:
            return np.zeros(2)
        v = self.r_trim[0] if s.V_ref is None else s.V_ref
        th = self.r_trim[1] if s.theta_ref is None else s.theta_ref
        return (np.array([v, th]) - self.r_trim) / self.r_scale

    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, frozenset[str]]:
        """Clip deviations u (3,) to the limits; return (clipped, names of clipped channels)."""
        clipped = np.minimum(np.maximum(u, self.u_low), self.u_high)
        hits = frozenset(
            name for name, a, b in zip(CHANNELS, u, clipped, strict=True) if a != b
        )
        return clipped, hits

    def command(
        self, u: np.ndarray, saturated: frozenset[str], integ: np.ndarray, w2, alpha_q_s
    ) -> Command:
        """A :class:`Command` from the deviation u (3,), scaled integrators and alpha/q."""
        x6, x7 = integ * self.int_scale
        state = LawState(
            x6=float(x6), x7=float(x7), w2=None if w2 is None else w2.copy(),
            alpha_hat=float(alpha_q_s[0] + self.trim_x[0]),
            q_hat=float(alpha_q_s[1] + self.trim_x[3]),
        )  # fmt: skip
        return Command(
            elevator_rad=float(u[0]), flap_rad=float(u[1]),
            throttle=float(u[2] + self.trim_u[2]), saturated=saturated, state=state,
        )  # fmt: skip
