"""The flight computer's half of a sample: sensor signals in, the set point, the D/A out.

The in-process harness, the two-process lockstep and the real-time node all take a sample
through these functions, in one order: the sensor frames merged
(:func:`bus.catalog.merge_frames`), the law stepped and its command checked
(:func:`law_sample`: a non-finite one ends the run ``diverged``), the D/A
(:func:`apply_dac`), and the applied values delivered (to the plant, or encoded in the
``controls`` frame).  The sample's ``fc.csv`` row is :func:`sample_row` (the record's columns:
:data:`SAMPLE_COLUMNS`).  Nothing here imports ``plant_sim``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from bus.catalog import Catalog, merge_frames, sensor_frames
from config.scenario_catalog import Scenario
from flight_computer.errors import CommandNotFinite
from flight_computer.signals import CHANNELS, Command, Measurement, Setpoint

SAMPLE_COLUMNS = (
    "t", "k", "V_meas", "theta_meas", "H_meas", "alpha_meas", "q_meas", "alpha_hat", "q_hat",
    "x6", "x7", "elevator_rad", "flap_rad", "throttle", "saturated",
)  # fmt: skip
"""``fc.csv``'s columns of every run (the real-time node adds its timing columns)."""


def measurement_of(values: Mapping[str, float], full_state: bool) -> Measurement:
    """The law's :class:`Measurement` from received sensor signals (``airspeed_ft_s``, ...)."""
    return Measurement(
        V=values["airspeed_ft_s"], theta=values["pitch_rad"], H=values["altitude_ft"],
        alpha=values.get("alpha_rad") if full_state else None,
        q=values.get("pitch_rate_rad_s") if full_state else None,
    )  # fmt: skip


def setpoint_of(trim_x: Sequence[float], scenario: Scenario) -> Setpoint:
    """The scenario's set point: the design trim's V and theta plus its ``setpoint_offset``."""
    return Setpoint(V_ref=float(trim_x[1] + scenario.setpoint_offset.V),
                    theta_ref=float(trim_x[2] + scenario.setpoint_offset.theta))


def received_sensors(catalog: Catalog, sensors: Mapping[str, float], measurement: str,
                     quantize: bool = True) -> dict[str, float]:
    """The sensor signals the flight computer receives in a ``measurement`` mode.

    The frames of :func:`bus.catalog.sensor_frames` through the catalog's A/D
    (``quantize``; else clipped to the frames' ranges only), as encode -> decode gives them.
    """
    convert = catalog.quantize if quantize else catalog.clip
    frames = sensor_frames(measurement)
    return merge_frames(frames, {frame: convert(frame, sensors)[0] for frame in frames})


def command_signals(command: Command) -> dict[str, float]:
    """The law's command as the ``controls`` frame's signals (before the D/A)."""
    return {name: getattr(command, name) for name in CHANNELS}


def apply_dac(catalog: Catalog, command: Command,
              quantize: bool = True) -> tuple[dict[str, float], frozenset[str]]:
    """The command through the D/A: the values the plant gets, and the saturated channels
    (the law's and the converter's full scale; ``quantize=False``: ideal converter)."""
    signals = command_signals(command)
    applied, dac_saturated = (catalog.quantize("controls", signals) if quantize
                              else (signals, frozenset()))
    return applied, command.saturated | dac_saturated


def law_sample(law, catalog: Catalog, measured: Mapping[str, float], setpoint: Setpoint,
               full_state: bool, t_s: float,
               quantize: bool = True) -> tuple[Command, dict[str, float], frozenset[str]]:
    """Sample ``t_s``: the law on the received signals, its command checked, through the D/A.

    Returns the command, the values the plant gets and the saturated channels
    (:func:`apply_dac`).

    Raises
    ------
    CommandNotFinite
        The law held its command (a non-finite input) or gave a non-finite one: the run has
        diverged (the plant's values grew past what the arithmetic holds).
    """
    command = law.step(measurement_of(measured, full_state), setpoint)
    if command.held or not all(map(math.isfinite, command_signals(command).values())):
        raise CommandNotFinite(f"the control law's input or output is not finite "
                               f"(measured {measured})", t_s)
    return (command, *apply_dac(catalog, command, quantize))


def sample_row(t: float, k: int, measured: Mapping[str, float], estimates: Sequence[float],
               integrators: Sequence[float], applied: Sequence[float],
               saturated: frozenset[str]) -> list:
    """One ``fc.csv`` row (:data:`SAMPLE_COLUMNS`): received signals (absent: ``nan``), the law's
    alpha and q, its integrators x6 and x7, the applied controls and the saturated ones."""
    return [t, k, measured["airspeed_ft_s"], measured["pitch_rad"], measured["altitude_ft"],
            measured.get("alpha_rad", ""), measured.get("pitch_rate_rad_s", ""),
            *estimates, *integrators, *applied, saturated]
