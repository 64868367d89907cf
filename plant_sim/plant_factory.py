"""Build the simulated aircraft of a run from the config and a scenario.

The plant's physics uses the scenario's plant-only parameter shifts, while the trim it adds to
the elevator and flap deviations on the bus is the *controller's* trim (nominal aircraft at the
scenario's operating point): that offset is the D/A's calibration, shared by both sides.
"""

from __future__ import annotations

import numpy as np

from config.full_config import RigConfig
from config.scenario_catalog import Scenario, controller_config, plant_config
from plant_sim.parameters import parameter_vector
from plant_sim.plant import Plant
from plant_sim.trim import TrimPoint, trim


def design_trim(cfg: RigConfig, scenario: Scenario) -> TrimPoint:
    """The controller's equilibrium: nominal aircraft at the scenario's operating point."""
    ctrl = controller_config(cfg, scenario)
    return trim(ctrl.aircraft, ctrl.controller.operating_point or ctrl.flight_condition)


def build_plant(cfg: RigConfig, scenario: Scenario) -> Plant:
    """The aircraft of ``scenario``: trim + initial offset, disturbance, plant-only shifts."""
    reference = design_trim(cfg, scenario)
    physics = plant_config(cfg, scenario)
    return Plant(
        params=parameter_vector(physics.aircraft),
        x=reference.x + np.array(scenario.initial_offset.as_list()),
        trim_u=reference.u,
        step_s=physics.simulation.plant_step_s,
        disturbance=np.array(scenario.disturbance.as_list()),
    )
