"""The fault spec: what ``rig soak --faults`` injects on every frame of a direction.

A spec is a comma-separated string (``drop=0.01,burst=5,delay=2ms,jitter=1ms,
duplicate=0.005,reorder=0.005,corrupt=0.005``), a YAML file holding a mapping with the same
keys (read by :func:`config.yaml_io.read_yaml`: a key given twice is refused, every float
notation is read) or a mapping.  :class:`FaultSpec` is a config model
(:class:`config.strict_model.StrictModel`); :func:`parse_faults` turns its validation errors
into one message naming the origin (``--faults`` or the file), the key, the value given and
the allowed range.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated

from pydantic import BeforeValidator, Field, ValidationError, model_validator

from config.errors import ConfigError
from config.strict_model import StrictModel
from config.yaml_io import read_yaml

MAX_BURST = 5
"""Longest burst of dropped frames: two bursts back to back (10 frames) still leave a gap the
4-bit alive counter tells apart from a frame that is a few counts behind (late or replayed:
the decoder's window is 3 to 4 counts)."""
MAX_RATE = 0.5
"""Largest probability of any one fault per frame."""
MAX_DELAY_S = 1.0
"""Largest delay or jitter."""
RATE_KEYS = ("drop", "duplicate", "reorder", "corrupt")
TIME_KEYS = ("delay", "jitter")
KEYS = (*RATE_KEYS, "burst", *TIME_KEYS)
RATE_RANGE = f"0 .. {MAX_RATE:g}"
BURST_RANGE = f"1 .. {MAX_BURST}"
TIME_RANGE = f"0 .. {MAX_DELAY_S * 1e3:g} ms"
ALLOWED = {**dict.fromkeys(RATE_KEYS, RATE_RANGE), **dict.fromkeys(TIME_KEYS, TIME_RANGE),
           "burst": f"{BURST_RANGE}: longer bursts wrap the 4-bit alive counter"}
"""Key -> its allowed range, as the error messages give it."""
_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


def _is_number(value: object, kinds: tuple[type, ...] = (int, float)) -> bool:
    return isinstance(value, kinds) and not isinstance(value, bool)


def _number(value: object, kinds: tuple[type, ...], convert: type, refusal: str):
    """``convert`` of a number of ``kinds`` or of a text of one (``--faults`` gives texts);
    anything else is refused with ``refusal``."""
    if _is_number(value, kinds):
        return convert(value)
    if isinstance(value, str):
        try:
            return convert(value)
        except ValueError:
            pass
    raise ValueError(refusal)


def _probability(value: object) -> float:
    return _number(value, (int, float), float, f"is not a probability (allowed {RATE_RANGE})")


def _whole_number(value: object) -> int:
    """An integer, or a text of one (a float, even ``5.0``, is refused)."""
    return _number(value, (int,), int, f"is not a whole number (allowed {BURST_RANGE})")


def _duration(value: object) -> float:
    """Seconds from a number (seconds) or a text with a unit: ``2ms``, ``0.5s``, ``100us``."""
    if _is_number(value):
        return float(value)
    text = str(value).strip().lower()
    for unit in ("ms", "us", "s"):
        if text.endswith(unit):
            number = text[: -len(unit)]
            break
    else:
        number, unit = text, "s"
    try:
        return float(number) * _UNITS[unit]
    except ValueError:
        raise ValueError(f"is not a duration (e.g. 2ms, 0.5s, 100us; allowed {TIME_RANGE})"
                         ) from None


Probability = Annotated[float, BeforeValidator(_probability), Field(ge=0.0, le=MAX_RATE)]
Burst = Annotated[int, BeforeValidator(_whole_number), Field(ge=1, le=MAX_BURST)]
Duration = Annotated[float, BeforeValidator(_duration), Field(ge=0.0, le=MAX_DELAY_S)]


class FaultSpec(StrictModel):
    """What to inject on every frame of a direction.

    Attributes
    ----------
    drop : float
        Probability that a frame starts a burst of dropped frames (0 .. 0.5).
    burst : int
        Frames dropped per drop event (1 .. :data:`MAX_BURST`).
    delay, jitter : float
        Every frame is delayed by ``delay`` plus a uniform draw in ``[-jitter, jitter]``
        (never below zero), seconds (0 .. 1); texts may carry a unit (``2ms``).
    duplicate, reorder, corrupt : float
        Probability that a frame is sent twice, swapped with the next one of its type, or
        sent with one bit flipped (a random bit of a random byte).
    """

    drop: Probability = 0.0
    burst: Burst = 1
    delay: Duration = 0.0
    jitter: Duration = 0.0
    duplicate: Probability = 0.0
    reorder: Probability = 0.0
    corrupt: Probability = 0.0

    @model_validator(mode="after")
    def _one_fault_per_frame(self) -> FaultSpec:
        total = sum(getattr(self, key) for key in RATE_KEYS)
        if total > 1.0:
            raise ValueError(f"drop + duplicate + reorder + corrupt = {total:g} > 1 (at most "
                             f"one fault hits a frame)")
        return self

    @property
    def active(self) -> bool:
        """Whether the spec changes anything."""
        return any((self.drop, self.delay, self.jitter, self.duplicate, self.reorder,
                    self.corrupt))

    def as_dict(self) -> dict:
        """The spec as plain numbers (seconds for delay and jitter)."""
        return self.model_dump()

    def __str__(self) -> str:
        parts = []
        for key in KEYS:
            value = getattr(self, key)
            if key == "burst" and not self.drop:
                continue
            if value:
                parts.append(f"{key}={value * 1e3:g}ms" if key in TIME_KEYS else f"{key}={value:g}")
        return ",".join(parts) or "none"


def _problem(error: Mapping, values: Mapping[str, object]) -> str:
    """One validation error of :class:`FaultSpec` in the words of the rig."""
    if not error["loc"]:  # the check across the rates names them itself
        return str(error["msg"]).removeprefix("Value error, ")
    key = str(error["loc"][0])
    if error["type"] == "extra_forbidden":
        return f"unknown fault {key!r}; allowed keys: {', '.join(KEYS)}"
    raw = values.get(key)
    if error["type"] == "value_error":  # not a number of the key's kind
        return f"{key}={raw!r} {error['ctx']['error']}"
    return f"{key}={raw} out of range (allowed {ALLOWED[key]})"  # also NaN


def validated(values: Mapping[str, object], origin: str) -> FaultSpec:
    """A :class:`FaultSpec` of ``values``; a :class:`ConfigError` names ``origin`` and every
    bad key with its allowed range."""
    try:
        return FaultSpec.model_validate(dict(values))
    except ValidationError as exc:
        problems = "; ".join(_problem(error, values) for error in exc.errors())
        raise ConfigError(f"{origin}: {problems}") from None


def parse_faults(spec: str | os.PathLike | Mapping | None) -> FaultSpec:
    """A :class:`FaultSpec` from ``key=value,...``, a YAML file or a mapping.

    Raises
    ------
    ConfigError
        Unknown key, bad value or value out of range (naming the key and the allowed range).
    """
    if spec is None or spec == "" or spec == "none":
        return FaultSpec()
    if isinstance(spec, Mapping):
        return validated(spec, "faults")
    text = str(spec)
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or (path.exists() and path.is_file()):
        data = read_yaml(path)  # refuses a key given twice, naming its lines
        if data is None:
            return FaultSpec()
        if not isinstance(data, dict):
            raise ConfigError(f"faults file {path}: expected a mapping of {', '.join(KEYS)}")
        return validated(data, f"faults file {path}")
    values: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value.strip():
            raise ConfigError(f"--faults: {item!r} is not key=value (keys: {', '.join(KEYS)})")
        key = key.strip()
        if key in values:
            raise ConfigError(f"--faults: {key!r} given twice ({key}={values[key]} and "
                              f"{key}={value.strip()}); give each key once")
        values[key] = value.strip()
    return validated(values, "--faults")
