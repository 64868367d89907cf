"""The whole rig's configuration: one typed section per YAML top-level key."""

from __future__ import annotations

from config.bus_schema import BusConfig
from config.controller_schema import ControllerConfig
from config.envelope_schema import EnvelopeConfig
from config.rig_schema import RigSettings
from config.schema import AircraftConfig, FlightCondition, SimulationConfig
from config.schema_base import StrictModel
from config.telemetry_schema import TelemetrySettings


class RigConfig(StrictModel):
    """Every setting of the rig; each has exactly one home."""

    aircraft: AircraftConfig
    flight_condition: FlightCondition
    simulation: SimulationConfig = SimulationConfig()
    bus: BusConfig = BusConfig()
    controller: ControllerConfig = ControllerConfig()
    rig: RigSettings = RigSettings()
    envelope: EnvelopeConfig = EnvelopeConfig()
    telemetry: TelemetrySettings = TelemetrySettings()
