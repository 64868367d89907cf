"""The SI edge: the bus's values (ft, ft/s, rad) as MAVLink messages (m, m/s, rad, deg·1e7).

:class:`Aircraft` holds the newest value of every signal the bridge heard and dead-reckons the
position from the home point along the configured track with the horizontal speed
``V cos(theta - alpha)``; each ``send_*`` function sends one message from it, in the units
its MAVLink definition states.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from config.telemetry_schema import HomePoint

FT = 0.3048
"""Metres per foot."""
EARTH_RADIUS_M = 6_378_137.0
"""WGS-84 equatorial radius (enough for a local dead-reckoned track)."""


@dataclass
class Aircraft:
    """Newest values from the bus (model units) and the dead-reckoned track.

    ``values`` holds the signals by name: sensors (``airspeed_ft_s``, ``pitch_rad``,
    ``altitude_ft``), controls (``elevator_rad``, ``flap_rad``, ``throttle``), truth
    (``alpha_rad``, ``pitch_rate_rad_s``), the flight computer's ``V_ref_ft_s``,
    ``theta_ref_rad``, ``sensor_age_ms``, ``alpha_hat_rad``, ``q_hat_rad_s`` and the nodes'
    ``overruns_plant``, ``overruns_fc``.
    """

    home: HomePoint
    values: dict[str, float] = field(default_factory=dict)
    distance_m: float = 0.0
    boot_s: float = field(default_factory=time.monotonic)
    _last_s: float | None = None

    def get(self, name: str, default: float = 0.0) -> float:
        """A signal's newest value, or ``default`` before it was heard."""
        return self.values.get(name, default)

    @property
    def gamma(self) -> float:
        """Flight-path angle theta - alpha [rad]."""
        return self.get("pitch_rad") - self.get("alpha_rad")

    def advance(self, now_s: float) -> None:
        """Integrate the track distance up to ``now_s`` (monotonic seconds)."""
        if self._last_s is not None and "airspeed_ft_s" in self.values:
            self.distance_m += self.ground_speed() * (now_s - self._last_s)
        self._last_s = now_s

    def ground_speed(self) -> float:
        """Horizontal speed [m/s] (no wind)."""
        return self.get("airspeed_ft_s") * FT * math.cos(self.gamma)

    def climb(self) -> float:
        """Vertical speed, up positive [m/s]."""
        return self.get("airspeed_ft_s") * FT * math.sin(self.gamma)

    def position(self) -> tuple[int, int, int, int]:
        """``lat, lon`` [deg·1e7], MSL and relative altitude [mm]."""
        track = math.radians(self.home.track_deg)
        north, east = self.distance_m * math.cos(track), self.distance_m * math.sin(track)
        lat = self.home.lat_deg + math.degrees(north / EARTH_RADIUS_M)
        lon = self.home.lon_deg + math.degrees(
            east / (EARTH_RADIUS_M * math.cos(math.radians(self.home.lat_deg))))
        rel = self.get("altitude_ft") * FT
        return round(lat * 1e7), round(lon * 1e7), round((self.home.alt_m + rel) * 1e3), \
            round(rel * 1e3)

    def velocity_ned_cm_s(self) -> tuple[int, int, int]:
        """Ground velocity north, east, down [cm/s]."""
        track = math.radians(self.home.track_deg)
        speed = self.ground_speed()
        return (round(speed * math.cos(track) * 100), round(speed * math.sin(track) * 100),
                round(-self.climb() * 100))

    def boot_ms(self) -> int:
        """Milliseconds since the bridge started (``time_boot_ms``)."""
        return int((time.monotonic() - self.boot_s) * 1000) & 0xFFFFFFFF


def send_attitude(mav, a: Aircraft) -> None:
    """ATTITUDE: pitch = theta [rad], pitch speed = q [rad/s], yaw = the track [rad]."""
    mav.attitude_send(a.boot_ms(), 0.0, a.get("pitch_rad"), _yaw(a), 0.0,
                      a.get("pitch_rate_rad_s"), 0.0)


def send_vfr_hud(mav, a: Aircraft) -> None:
    """VFR_HUD: airspeed, ground speed [m/s], heading [deg], throttle [%], alt MSL [m], climb."""
    mav.vfr_hud_send(a.get("airspeed_ft_s") * FT, a.ground_speed(), round(a.home.track_deg),
                     round(a.get("throttle") * 100), a.home.alt_m + a.get("altitude_ft") * FT,
                     a.climb())


def send_global_position(mav, a: Aircraft) -> None:
    """GLOBAL_POSITION_INT: dead-reckoned position, NED velocity [cm/s], heading [cdeg]."""
    lat, lon, alt, rel = a.position()
    vx, vy, vz = a.velocity_ned_cm_s()
    mav.global_position_int_send(a.boot_ms(), lat, lon, alt, rel, vx, vy, vz,
                                 round(a.home.track_deg * 100))


def send_hil_state(mav, a: Aircraft) -> None:
    """HIL_STATE_QUATERNION: the plant's truth (accelerations are not on the bus: 0)."""
    lat, lon, alt, _rel = a.position()
    vx, vy, vz = a.velocity_ned_cm_s()
    speed = round(a.get("airspeed_ft_s") * FT * 100)
    mav.hil_state_quaternion_send(
        int((time.monotonic() - a.boot_s) * 1e6), _quaternion(a.get("pitch_rad"), _yaw(a)),
        0.0, a.get("pitch_rate_rad_s"), 0.0, lat, lon, alt, vx, vy, vz, speed, speed, 0, 0, 0)


NAMED_VALUES = {
    "alpha": lambda a: a.get("alpha_rad"),
    "elevator": lambda a: a.get("elevator_rad"),
    "flap": lambda a: a.get("flap_rad"),
    "alpha_err": lambda a: a.get("alpha_rad") - a.get("alpha_hat_rad"),
    "q_err": lambda a: a.get("pitch_rate_rad_s") - a.get("q_hat_rad_s"),
    "miss_plant": lambda a: a.get("overruns_plant"),
    "miss_fc": lambda a: a.get("overruns_fc"),
    "sensor_age": lambda a: a.get("sensor_age_ms") / 1000.0,
}
"""NAMED_VALUE_FLOAT names (<= 10 characters) and values: rad, rad/s, counts, s."""


def send_named_values(mav, a: Aircraft) -> None:
    """One NAMED_VALUE_FLOAT per :data:`NAMED_VALUES` entry."""
    for name, value in NAMED_VALUES.items():
        mav.named_value_float_send(a.boot_ms(), name.encode(), float(value(a)))


def _yaw(a: Aircraft) -> float:
    return math.radians(a.home.track_deg)


def _quaternion(pitch: float, yaw: float) -> list[float]:
    """[w, x, y, z] of roll 0, ``pitch``, ``yaw`` (ZYX Euler angles)."""
    cp, sp, cy, sy = math.cos(pitch / 2), math.sin(pitch / 2), math.cos(yaw / 2), math.sin(yaw / 2)
    return [cp * cy, -sp * sy, sp * cy, cp * sy]
