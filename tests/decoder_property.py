"""The hostile-input property of the receive path, shared by the hypothesis test and the atheris
fuzz run (``tests/test_fuzz_decoder.py``, ``bench/fuzz_codec.py``).

Any arbitration id and any bytes handed to :meth:`bus.codec.FrameDecoder.decode` give either a
decoded frame whose values are all finite (and, for a ``sensors`` frame, a finite command from
the law the flight computer feeds with it) or a :class:`~bus.codec.Rejection` charged to a
counter; never an exception.  Nothing here is used by the rig itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from bus.codec import STAT_KEYS, DecodedFrame, FrameDecoder, Rejection

if TYPE_CHECKING:
    from flight_computer.law import Command, ControlLaw


class PropertyViolation(AssertionError):
    """The decode path broke the property (the message names the frame)."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """What one hostile frame gave.

    Attributes
    ----------
    name : str
        Frame name or ``"unknown"``.
    accepted : bool
    kind : str
        The rejection counter (``""`` when accepted).
    values : dict or None
        Decoded values when accepted.
    command : Command or None
        The law's command when a ``sensors`` frame was fed to it.
    """

    name: str
    accepted: bool
    kind: str
    values: dict | None
    command: Command | None


def _describe(arbitration_id: int, data) -> str:
    return f"frame id {arbitration_id!r}, data {bytes(data).hex() or '(empty)'}"


def check_decode(
    decoder: FrameDecoder, arbitration_id: int, data, law: ControlLaw | None = None
) -> Outcome:
    """Decode one frame and check the property; feed a decoded ``sensors`` frame to ``law``.

    Raises
    ------
    PropertyViolation
        The decoder raised, returned something else, a decoded value is not a finite number,
        a rejection is of an unknown kind, or the law's command is not finite.
    """
    try:
        result = decoder.decode(arbitration_id, data, 0.0)
    except Exception as exc:
        raise PropertyViolation(
            f"decode raised {exc!r} for {_describe(arbitration_id, data)}") from exc
    if isinstance(result, Rejection):
        if result.kind not in STAT_KEYS:
            raise PropertyViolation(f"rejection kind {result.kind!r} is no counter")
        return Outcome(result.name, False, result.kind, None, None)
    if not isinstance(result, DecodedFrame):
        raise PropertyViolation(f"decode returned {result!r}")
    expected = decoder.catalog.frames[result.name].signal_names
    if tuple(result.values) != expected:
        raise PropertyViolation(f"{result.name}: values {list(result.values)} != {expected}")
    bad = {k: v for k, v in result.values.items() if not math.isfinite(v)}
    if bad:
        raise PropertyViolation(f"non-finite {bad} from {_describe(arbitration_id, data)}")
    command = None
    if law is not None and result.name == "sensors" and law.settings.measurement == "observer":
        from flight_computer.sampling import measurement_of

        command = law.step(measurement_of(result.values, full_state=False))
        figures = (command.elevator_rad, command.flap_rad, command.throttle)
        if not all(math.isfinite(v) for v in figures):
            raise PropertyViolation(
                f"law command {figures} from {_describe(arbitration_id, data)}")
    return Outcome(result.name, True, "", result.values, command)
