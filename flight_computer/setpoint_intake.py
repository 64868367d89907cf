"""The set points a flight computer takes from the bus (the ground station's, the dashboard's).

A ``setpoint`` frame waits for the next sample (:meth:`SetpointIntake.receive`); there
:meth:`SetpointIntake.take` applies it if it lies inside ``telemetry.envelope``, else refuses
it and the set point in force stays.  A repetition of the set point in force, or of the last
refused one, is no news (a ground station repeats its frame).  Each decision is an event and
a ``setpoints.csv`` row (:data:`SETPOINT_COLUMNS`).
"""

from __future__ import annotations

from collections.abc import Mapping

from config.telemetry_schema import SetpointEnvelope
from flight_computer.signals import Setpoint

SETPOINT_COLUMNS = ("t", "k", "mono_s", "V_ref", "theta_ref", "accepted", "reason")
"""``setpoints.csv``: each set point and the sample it took effect at (or its refusal)."""


class SetpointIntake:
    """The set point in force, and a received one waiting for the next sample.

    Parameters
    ----------
    initial : Setpoint
        The scenario's (:func:`flight_computer.sampling.setpoint_of`).
    envelope : SetpointEnvelope
        ``telemetry.envelope``: the set points accepted.
    """

    def __init__(self, initial: Setpoint, envelope: SetpointEnvelope) -> None:
        self.setpoint = initial
        self.envelope = envelope
        self.waiting: Mapping[str, float] | None = None  # a setpoint frame's signals
        self._refused: tuple[float, float] | None = None

    def initial_row(self, mono_s: float) -> dict:
        """The ``setpoints.csv`` row of the set point in force at the start."""
        return {"t": 0.0, "k": 0, "mono_s": mono_s, "V_ref": self.setpoint.V_ref,
                "theta_ref": self.setpoint.theta_ref, "accepted": 1, "reason": "initial"}

    def receive(self, values: Mapping[str, float]) -> None:
        """A ``setpoint`` frame's signals (``airspeed_ft_s``, ``pitch_rad``): taken at the next
        sample (a newer frame replaces one still waiting)."""
        self.waiting = values

    def take(self, t: float, k: int, mono_s: float) -> tuple[str, str, dict] | None:
        """At sample ``k`` (time ``t``, taken at ``mono_s``): apply or refuse the waiting set
        point; its event ``(kind, detail)`` and ``setpoints.csv`` row, or ``None`` (nothing
        waiting, or a repetition)."""
        values, self.waiting = self.waiting, None
        if values is None:
            return None
        V, theta = values["airspeed_ft_s"], values["pitch_rad"]  # noqa: N806
        if (V, theta) in ((self.setpoint.V_ref, self.setpoint.theta_ref), self._refused):
            return None
        reason = self.envelope.refusal("airspeed_ft_s", V) or self.envelope.refusal(
            "pitch_rad", theta)
        if reason is None:
            self.setpoint = Setpoint(V_ref=V, theta_ref=theta)
        self._refused = None if reason is None else (V, theta)
        detail = f"V_ref={V:.4f} theta_ref={theta:.5f}" + (f": {reason}" if reason else "")
        return ("setpoint" if reason is None else "setpoint_refused", detail,
                {"t": t, "k": k, "mono_s": mono_s, "V_ref": V, "theta_ref": theta,
                 "accepted": int(reason is None), "reason": reason or ""})
