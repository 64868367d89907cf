"""Build a ready control law from the config (design + settings): the one place that does both.

This module designs (and so linearizes the plant); the law module itself never imports the
plant.  Run-time code that must stay plant-free builds its law from a stored design instead.
"""

from __future__ import annotations

from pydantic import ValidationError

from config.controller_schema import LawSettings
from config.errors import ConfigError
from config.full_config import RigConfig
from flight_computer.law import ControlLaw
from flight_computer.lqr_design import design_controller

#: Laws already built in this process, by (config as JSON, T): sweeps, envelopes and
#: campaigns run many points on one design, and the design (LQR, observer, the observer's
#: discretization) costs far more than a run.  Each call gets a fresh, reset copy.
_LAWS: dict[tuple[str, float | None], ControlLaw] = {}
_MAX_LAWS = 64


def law_settings(cfg: RigConfig, sample_time_s: float | None = None) -> LawSettings:
    """``cfg.controller.law``, with the sample time replaced if ``sample_time_s`` is given.

    The replaced settings are validated again (so tau < T is still enforced).
    """
    settings = cfg.controller.law
    if sample_time_s is None:
        return settings
    try:
        return LawSettings.model_validate({**settings.model_dump(), "sample_time_s": sample_time_s})
    except ValidationError as exc:
        problems = "; ".join(err["msg"] for err in exc.errors())
        raise ConfigError(
            f"controller.law with sample_time_s={sample_time_s}: {problems}"
        ) from None


def build_law(cfg: RigConfig, sample_time_s: float | None = None) -> ControlLaw:
    """Design from ``cfg`` (at ``sample_time_s`` for the discrete mode) and build the law.

    Parameters
    ----------
    cfg : RigConfig
    sample_time_s : float, optional
        T [s]; default ``controller.law.sample_time_s``.
    """
    key = (cfg.model_dump_json(), sample_time_s)
    law = _LAWS.get(key)
    if law is None:
        settings = law_settings(cfg, sample_time_s)
        if len(_LAWS) >= _MAX_LAWS:
            _LAWS.clear()
        law = _LAWS[key] = ControlLaw(design_controller(cfg, settings.sample_time_s), settings)
    return law.fresh_copy()
