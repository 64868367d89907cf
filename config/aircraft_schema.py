"""Typed config sections of the aircraft and its flight condition."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, model_validator

from config.strict_model import Pair, StrictModel, check_pair

Positive = Annotated[float, Field(gt=0)]




class ControlLimits(StrictModel):
    """Absolute control limits [min, max] (rad, rad, 0..1) that a trim must respect."""

    elevator_rad: Pair = (-3.5, 3.5)
    flap_rad: Pair = (-0.6, 1.0)
    throttle: Pair = (0.0, 1.0)

    @model_validator(mode="after")
    def _ordered(self) -> ControlLimits:
        for name in ("elevator_rad", "flap_rad", "throttle"):
            check_pair(name, getattr(self, name))
        if self.throttle[0] < 0.0 or self.throttle[1] > 1.0:
            raise ValueError(f"throttle limits must lie within [0, 1], got {list(self.throttle)}")
        return self


class AircraftConfig(StrictModel):
    """Table 3 of the thesis, with the ERRATA resolutions (units in config/aircraft.yaml)."""

    Cl0: float
    Cla: Positive
    Clf: float
    Cd0: Annotated[float, Field(ge=0)]
    Cdcl: Annotated[float, Field(ge=0)]
    Cdf: float
    Cm0: float
    Cmcl0: float
    Cme: Annotated[float, Field(lt=0)]
    Cmf: float
    Cpo: Positive
    Cph: float
    Cpn: float
    Cpnt: float
    Cbo: float
    Cbn: float
    Cbp: float
    Cbh: float
    Cto: float
    Ctv: float
    Cth: float
    Ctvh: float
    N: Positive
    Ne: Annotated[int, Field(ge=1, le=8)]
    W: Positive
    Iyy: Positive
    S: Positive
    c: Positive
    Xcg: Annotated[float, Field(gt=-10.0, lt=10.0)]
    rho: Annotated[float, Field(gt=0, lt=0.1)]
    g: Positive
    limits: ControlLimits = ControlLimits()

    @property
    def mass(self) -> float:
        """Mass M = W / g [slug]."""
        return self.W / self.g

    @property
    def Cmcl(self) -> float:  # noqa: N802 - the thesis's symbol
        """Moment per lift coefficient, Cmcl = Cmcl0 + Xcg / c (ERRATA 7)."""
        return self.Cmcl0 + self.Xcg / self.c


class FlightCondition(StrictModel):
    """A level-flight condition to trim at: airspeed, altitude, pitch (= alpha)."""

    V: Annotated[float, Field(gt=0, lt=1000.0)]
    H: Annotated[float, Field(ge=0, lt=60000.0)]
    theta: Annotated[float, Field(gt=-math.pi / 2, lt=math.pi / 2)] = 0.0


class DivergenceLimits(StrictModel):
    """Physical range of the states; leaving it ends a run with the verdict ``diverged``."""

    V_ft_s: Pair = (60.0, 400.0)
    alpha_rad: Pair = (-0.8, 0.8)
    theta_rad: Pair = (-1.2, 1.2)
    q_rad_s: Pair = (-5.0, 5.0)
    H_ft: Pair = (-5000.0, 30000.0)

    @model_validator(mode="after")
    def _ordered(self) -> DivergenceLimits:
        for name in type(self).model_fields:
            check_pair(name, getattr(self, name))
        return self


class ResponseCriteria(StrictModel):
    """How a recorded response is judged: settling bands, saturation share, growth, damping."""

    settle_band_V_ft_s: Positive = 1.0
    settle_band_theta_rad: Positive = 0.005
    saturated_fraction: Annotated[float, Field(ge=0, le=1)] = 0.1
    marginal_growth_per_s: Positive = 0.01
    oscillatory_damping: Annotated[float, Field(ge=0, le=1)] = 0.1


class SimulationConfig(StrictModel):
    """Numerical settings of the plant integration, shared by every harness."""

    plant_step_s: Annotated[float, Field(gt=0, le=0.05)] = 0.001
    divergence: DivergenceLimits = DivergenceLimits()
    response: ResponseCriteria = ResponseCriteria()
