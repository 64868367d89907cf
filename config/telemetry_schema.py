"""Typed settings of the MAVLink telemetry bridge (``telemetry:`` in ``config/telemetry.yaml``).

Ground-station address, stream rates, home point and track, signing key source and the set-point
envelope the bridge (and the flight computer) enforce.  Every field has a default.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from config.strict_model import Pair, StrictModel, check_pair

Rate = Annotated[float, Field(ge=0, le=50)]


class StreamRates(StrictModel):
    """Messages per second of each stream (0 turns a stream off)."""

    heartbeat: Rate = 1.0
    sys_status: Rate = 1.0
    system_time: Rate = 1.0
    attitude: Rate = 10.0
    vfr_hud: Rate = 4.0
    global_position_int: Rate = 5.0
    hil_state_quaternion: Rate = 10.0
    named_value_float: Rate = 2.0


class HomePoint(StrictModel):
    """Where the aircraft starts and the fixed track it flies (position is dead reckoned).

    Attributes
    ----------
    lat_deg, lon_deg : float
        WGS-84 start point [deg].
    alt_m : float
        MSL altitude of the ground at home [m]; the model's altitude is added.
    track_deg : float
        Course over ground [deg from north].
    """

    lat_deg: Annotated[float, Field(ge=-90, le=90)] = 40.1164
    lon_deg: Annotated[float, Field(ge=-180, le=180)] = -88.2434
    alt_m: float = 222.0
    track_deg: Annotated[float, Field(ge=0, lt=360)] = 90.0


class SigningSettings(StrictModel):
    """MAVLink 2 signing key source (never the repository).

    Attributes
    ----------
    key_file : str or None
        File holding the key: 64 hex digits (32 bytes) or a passphrase (SHA-256, as
        MAVProxy's ``signing setup PASSPHRASE``).
    key_env : str or None
        Environment variable holding the key in the same form (used when ``key_file`` is
        not set).
    link_id : int
        Link id of the bridge's signed stream.
    """

    key_file: str | None = None
    key_env: str | None = "HILRIG_MAVLINK_KEY"
    link_id: Annotated[int, Field(ge=0, le=255)] = 1


class SetpointEnvelope(StrictModel):
    """Set points a ground station may command (model units; outside: refused).

    Attributes
    ----------
    airspeed_ft_s : [min, max]
        V_ref [ft/s].
    pitch_rad : [min, max]
        theta_ref [rad].
    """

    airspeed_ft_s: Pair = (150.0, 230.0)
    pitch_rad: Pair = (-0.1, 0.1)

    @model_validator(mode="after")
    def _ordered(self) -> SetpointEnvelope:
        check_pair("airspeed_ft_s", self.airspeed_ft_s)
        check_pair("pitch_rad", self.pitch_rad)
        return self

    def refusal(self, signal: str, value: float) -> str | None:
        """Why ``value`` of ``signal`` (a ``setpoint`` frame signal) is refused, or ``None``."""
        low, high = getattr(self, signal)
        if low <= value <= high:
            return None
        return f"{signal} {value:.4g} outside [{low:g}, {high:g}] (telemetry.envelope)"


class TelemetrySettings(StrictModel):
    """The ``telemetry`` section.

    Attributes
    ----------
    gcs : str
        pymavlink connection string of the ground station.
    system_id, component_id : int
        MAVLink ids of the bridge (the vehicle).
    rates : StreamRates
    home : HomePoint
    signing : SigningSettings
    envelope : SetpointEnvelope
    bus_rate_hz : float
        Rate of the ``truth`` (plant), ``fc_state`` and ``status`` frames the nodes publish
        for the bridge.
    tick_hz : float
        The bridge's loop rate (the fastest stream cannot exceed it).
    setpoint_repeats : int
        How many times a new set point frame is sent.
    receive_buffer_bytes : int
        Receive buffer asked for the ground station's socket; the kernel caps it at
        ``net.core.rmem_max`` (the size granted is reported in ``gcs_input``).
    """

    gcs: str = "udpout:127.0.0.1:14550"
    system_id: Annotated[int, Field(ge=1, le=255)] = 1
    component_id: Annotated[int, Field(ge=1, le=255)] = 1
    rates: StreamRates = StreamRates()
    home: HomePoint = HomePoint()
    signing: SigningSettings = SigningSettings()
    envelope: SetpointEnvelope = SetpointEnvelope()
    bus_rate_hz: Annotated[float, Field(gt=0, le=100)] = 10.0
    tick_hz: Annotated[float, Field(gt=0, le=200)] = 50.0
    setpoint_repeats: Annotated[int, Field(ge=1, le=10)] = 3
    receive_buffer_bytes: Annotated[int, Field(ge=4096, le=256 << 20)] = 4 << 20
