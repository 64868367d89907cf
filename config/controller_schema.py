"""Typed settings of the flight computer: LQR weights, observer gain, the sampled law, analysis.

Every field has a default, so ``ControllerConfig()`` is valid: the thesis's continuous design
(Appendix D as resolved by ERRATA 11-15) run digitally every 0.05 s through a ZOH-discretized
reduced-order observer.  ``config/controller.yaml`` repeats the defaults with comments.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from config.aircraft_schema import FlightCondition
from config.strict_model import Pair, StrictModel, check_pair

PositiveList = Annotated[list[Annotated[float, Field(gt=0)]], Field(strict=False)]
NonNegativeList = Annotated[list[Annotated[float, Field(ge=0)]], Field(strict=False)]
Matrix = Annotated[list[list[float]], Field(strict=False)]

#: ERRATA 15: the observer the thesis ran (scaled units; rows alpha, q; columns V, theta, H,
#: x6, x7).  The OCR line "0.07998.99" reads 0.079, 98.99.
THESIS_OBSERVER_GAIN: tuple[tuple[float, ...], ...] = (
    (72.49, -0.74, 0.0, 0.0, 0.0),
    (0.079, 98.99, 0.0, 0.0, 0.0),
)



class LqrWeights(StrictModel):
    """LQR cost J = integral(x' Q x + u' R u) on the scaled augmented model.

    Attributes
    ----------
    Q_sqrt_diag : list of 7 float
        Square roots of Q's diagonal, states [alpha, V/100, theta, q, H/100, x6/100, x7];
        Appendix D prints these as "C" (ERRATA 11).
    R_diag : list of 3 float
        R's diagonal for [elevator, flap, throttle]; Appendix D prints the inverse
        (10, 0.14, 2) (ERRATA 12).
    """

    Q_sqrt_diag: NonNegativeList = Field(
        default_factory=lambda: [0.05, 1.2, 0.05, 0.1, 0.25, 2.5, 2.5], min_length=7, max_length=7
    )
    R_diag: PositiveList = Field(
        default_factory=lambda: [1 / 10.0, 1 / 0.14, 1 / 2.0], min_length=3, max_length=3
    )


class ObserverConfig(StrictModel):
    """How the reduced-order observer's gain K (2x5, scaled) is chosen.

    Attributes
    ----------
    gain : {"thesis", "riccati", "place"}
        ``thesis``: ``thesis_K`` (ERRATA 15).  ``riccati``: dual LQR on (A22, A12) with
        ``riccati_Q_diag`` (2, on [alpha, q]) and ``riccati_R_diag`` (5, on y = [V/100, theta,
        H/100, x6/100, x7]).  ``place``: eig(A22 - K A12) = ``poles`` [1/s].  In the
        ``discrete`` design mode the same choice is made on the discretized model: thesis and
        place poles s map to z = exp(s T); riccati uses the discrete Riccati equation.
    thesis_K : 2x5 list
        The thesis's gain (rows alpha, q; columns V, theta, H, x6, x7; scaled units).
    poles : list of 2 float
        Observer poles for ``place`` [1/s], real and distinct.
    """

    gain: Literal["thesis", "riccati", "place"] = "thesis"
    thesis_K: Matrix = Field(default_factory=lambda: [list(row) for row in THESIS_OBSERVER_GAIN])
    riccati_Q_diag: PositiveList = Field(
        default_factory=lambda: [1.0, 1.0], min_length=2, max_length=2
    )
    riccati_R_diag: PositiveList = Field(
        default_factory=lambda: [1.9e-4, 1.02e-4, 1.0e4, 1.0, 1.0], min_length=5, max_length=5
    )
    poles: Annotated[list[Annotated[float, Field(lt=0)]], Field(strict=False)] = Field(
        default_factory=lambda: [-13.0, -100.0], min_length=2, max_length=2
    )

    @model_validator(mode="after")
    def _shapes(self) -> ObserverConfig:
        if len(self.thesis_K) != 2 or any(len(row) != 5 for row in self.thesis_K):
            raise ValueError(
                "thesis_K must be 2 rows (alpha, q) of 5 columns (V, theta, H, x6, x7)"
            )
        if self.poles[0] == self.poles[1]:
            raise ValueError(f"poles must be distinct, got {self.poles}")
        return self


class LawLimits(StrictModel):
    """Command limits of the law: elevator and flap as deviations from trim, throttle absolute.

    The defaults equal the D/A spans of the bus's ``controls`` frame (elevator, flap +-0.5 rad
    deviation; throttle 0..1).
    """

    elevator_dev_rad: Pair = (-0.5, 0.5)
    flap_dev_rad: Pair = (-0.5, 0.5)
    throttle: Pair = (0.0, 1.0)

    @model_validator(mode="after")
    def _ordered(self) -> LawLimits:
        for name in ("elevator_dev_rad", "flap_dev_rad", "throttle"):
            check_pair(name, getattr(self, name))
        if self.throttle[0] < 0.0 or self.throttle[1] > 1.0:
            raise ValueError(f"throttle limits must lie within [0, 1], got {list(self.throttle)}")
        return self


class LawSettings(StrictModel):
    """The sampled control law (``flight_computer.law.ControlLaw``).

    Attributes
    ----------
    sample_time_s : float
        Sample time T [s].  Default 0.05 s: the thesis's loop went unstable at 0.08 s and its
        program took about 0.01 s.  ``rig predict`` gives the critical T of each law setting
        (README table); some (``delay_one_sample``, the ``euler`` observer) are unstable at
        the default: choose T below their critical T when selecting them.
    observer_discretization : {"zoh", "euler", "tustin"}
        How the continuous observer dw/dt = G1 w + G2 y + G3 u is turned into a sampled
        update (inputs held over the sample).  Ignored by the ``discrete`` design, whose
        observer is already discrete.
    integrator_discretization : {"euler", "backward_euler", "trapezoid"}
        x6, x7 update: ``euler`` s[k+1] = s[k] + T e[k] (the value used at k excludes e[k]);
        ``backward_euler`` uses s[k-1] + T e[k]; ``trapezoid`` s[k-1] + T (e[k-1] + e[k]) / 2.
    computation_delay_s : float
        tau, 0 <= tau < T: the command computed at sample k is applied tau after the sample.
        The law does not wait; the harness or node applies its command late.
    delay_one_sample : bool
        The law itself returns the previous sample's command (a whole-sample delay).
    measurement : {"observer", "full_state"}
        ``observer``: V, theta, H measured, alpha and q estimated; ``full_state``: all five.
    limits : LawLimits
        Command limits; a clipped channel is reported in ``Command.saturated``.
    """

    sample_time_s: Annotated[float, Field(gt=0, le=1.0)] = 0.05
    observer_discretization: Literal["zoh", "euler", "tustin"] = "zoh"
    integrator_discretization: Literal["euler", "backward_euler", "trapezoid"] = "euler"
    computation_delay_s: Annotated[float, Field(ge=0)] = 0.0
    delay_one_sample: bool = False
    measurement: Literal["observer", "full_state"] = "observer"
    limits: LawLimits = LawLimits()

    @model_validator(mode="after")
    def _delay_below_sample(self) -> LawSettings:
        if not self.computation_delay_s < self.sample_time_s:
            raise ValueError(
                f"computation_delay_s ({self.computation_delay_s}) must be < sample_time_s "
                f"({self.sample_time_s}); use delay_one_sample: true for a whole-sample delay"
            )
        return self


class AnalysisConfig(StrictModel):
    """The sampled-data stability scan of ``rig predict``.

    Attributes
    ----------
    T_min, T_max : float
        Scanned sample-time range [s]; no crossing below ``T_max`` gives ``critical_T = null``.
    points : int
        Grid points of the rho(T) curve (the crossing is then bisected).
    tolerance_s : float
        Bisection tolerance on the critical T [s].
    """

    T_min: Annotated[float, Field(gt=0)] = 0.002
    T_max: Annotated[float, Field(gt=0, le=5.0)] = 0.3
    points: Annotated[int, Field(ge=3, le=2000)] = 150
    tolerance_s: Annotated[float, Field(gt=0)] = 1e-4

    @model_validator(mode="after")
    def _ordered(self) -> AnalysisConfig:
        if not self.T_min < self.T_max:
            raise ValueError(f"T_min ({self.T_min}) must be < T_max ({self.T_max})")
        return self


class ControllerConfig(StrictModel):
    """The flight computer: design mode, LQR weights, observer, law settings, analysis.

    Attributes
    ----------
    design : {"continuous", "discrete"}
        ``continuous``: the thesis's LQR and observer on the continuous model, applied
        digitally.  ``discrete``: dlqr on the ZOH-discretized model at T (integrators as
        forward-Euler sums) and a discrete reduced-order observer designed at T.
    operating_point : FlightCondition or None
        Where the law is flown, if not at its design condition (``flight_condition``): the
        gains stay those of the design condition, while the deviations (and the D/A's trim
        offset) are taken about this point's trim.  The thesis's equilibrium shift (fig. 5.5)
        and every off-nominal operating point use this: its DEC-10 program could not
        redesign the gains.
    """

    design: Literal["continuous", "discrete"] = "continuous"
    operating_point: FlightCondition | None = None
    weights: LqrWeights = LqrWeights()
    observer: ObserverConfig = ObserverConfig()
    law: LawSettings = LawSettings()
    analysis: AnalysisConfig = AnalysisConfig()
