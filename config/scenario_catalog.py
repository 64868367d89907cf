"""The scenario catalog (``config/scenarios/*.yaml``): the thesis's figures 5.x and 8.x.

A scenario says how a run starts and what disturbs it: an initial offset from trim, a constant
disturbance added to ``xdot``, a set-point change, an operating point other than the nominal,
and parameter shifts of the *plant only* (the controller keeps its nominal design, as in the
thesis).  Each catalog file is listed twice: as ``NAME`` (observer) and ``NAME-full-state``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError

from config.aircraft_schema import FlightCondition
from config.errors import ConfigError
from config.full_config import RigConfig
from config.loader import DEFAULT_CONFIG_DIR, apply_overrides, validate_tree
from config.strict_model import StrictModel
from config.verdicts import RESPONSE
from config.yaml_io import read_yaml

FULL_STATE_SUFFIX = "-full-state"
ResponseVerdict = Literal[tuple(v.value for v in RESPONSE)]
"""A response's verdict (:data:`config.verdicts.RESPONSE`)."""


class StateOffset(StrictModel):
    """Offsets of ``[alpha, V, theta, q, H]`` (rad, ft/s, rad, rad/s, ft) or of their rates."""

    alpha: float = 0.0
    V: float = 0.0
    theta: float = 0.0
    q: float = 0.0
    H: float = 0.0

    def as_list(self) -> list[float]:
        """``[alpha, V, theta, q, H]``."""
        return [self.alpha, self.V, self.theta, self.q, self.H]


class SetpointOffset(StrictModel):
    """Change of the tracked set points from trim: airspeed [ft/s], pitch [rad]."""

    V: float = 0.0
    theta: float = 0.0


class Scenario(StrictModel):
    """One catalog entry (see the module docstring)."""

    name: str
    description: str
    figures: str = ""
    duration_s: Annotated[float, Field(gt=0, le=3600)] = 10.0
    initial_offset: StateOffset = StateOffset()
    disturbance: StateOffset = StateOffset()
    setpoint_offset: SetpointOffset = SetpointOffset()
    equilibrium: FlightCondition | None = None
    plant_overrides: list[str] = []
    overrides: list[str] = []
    expected_verdict: dict[str, ResponseVerdict] = {}


def scenario_directory(config_dir: str | Path | None = None) -> Path:
    """The catalog directory: ``<config>/scenarios``."""
    return Path(config_dir or DEFAULT_CONFIG_DIR) / "scenarios"


def list_scenarios(config_dir: str | Path | None = None) -> list[Scenario]:
    """Every catalog entry, observer and full-state variants, sorted by file name.

    Raises
    ------
    ConfigError
        The config directory has no ``scenarios/`` folder, or it holds no ``*.yaml``.
    """
    directory = scenario_directory(config_dir)
    if not directory.is_dir():
        raise ConfigError(f"no scenario catalog: {directory} is not a directory (a config "
                          f"directory holds its scenarios in scenarios/*.yaml)")
    if not any(directory.glob("*.yaml")):
        raise ConfigError(f"no scenario catalog: {directory} holds no *.yaml files")
    entries = []
    for path in sorted(directory.glob("*.yaml")):
        base = _read(path)
        entries += [base, _full_state(base)]
    return entries


def load_scenario(name: str, config_dir: str | Path | None = None) -> Scenario:
    """The entry ``name`` (``NAME`` or ``NAME-full-state``); an unknown name lists the catalog."""
    base_name = name.removesuffix(FULL_STATE_SUFFIX)
    path = scenario_directory(config_dir) / f"{base_name}.yaml"
    if not path.is_file():
        known = ", ".join(s.name for s in list_scenarios(config_dir))
        raise ConfigError(f"unknown scenario {name!r}; the catalog has: {known}")
    base = _read(path)
    return _full_state(base) if name.endswith(FULL_STATE_SUFFIX) else base


def controller_config(cfg: RigConfig, scenario: Scenario) -> RigConfig:
    """The config the flight computer sees: scenario overrides, no plant shifts.

    A scenario's ``equilibrium`` becomes ``controller.operating_point``: the law keeps the
    gains of its design condition and takes its deviations about that point's trim.
    """
    return _with(cfg, scenario.overrides, scenario.equilibrium, False, f"scenario {scenario.name}")


def plant_config(cfg: RigConfig, scenario: Scenario) -> RigConfig:
    """The config of the simulated aircraft: the controller's, plus the plant-only shifts.

    Its ``flight_condition`` is the scenario's ``equilibrium`` (where the aircraft flies).
    """
    return _with(
        cfg,
        [*scenario.overrides, *scenario.plant_overrides],
        scenario.equilibrium,
        True,
        f"scenario {scenario.name}",
    )


def _with(
    cfg: RigConfig,
    overrides: list[str],
    condition: FlightCondition | None,
    as_flight_condition: bool,
    origin: str,
) -> RigConfig:
    tree: dict[str, Any] = cfg.model_dump(mode="python")
    if condition is not None:
        tree["controller"]["operating_point"] = condition.model_dump()
        if as_flight_condition:
            tree["flight_condition"] = condition.model_dump()
    keys = apply_overrides(tree, overrides, f"{origin}:")
    return validate_tree(tree, {}, keys)


def _read(path: Path) -> Scenario:
    data = read_yaml(path)
    try:
        if not isinstance(data, dict) or set(data) != {"scenario"}:
            raise ConfigError(f"{path}: expected one top-level key 'scenario'")
        return Scenario.model_validate({"name": path.stem, **data["scenario"]})
    except ValidationError as exc:
        problems = "; ".join(
            f"scenario.{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()
        )
        raise ConfigError(f"{path}: {problems}") from None


def _full_state(base: Scenario) -> Scenario:
    return base.model_copy(
        update={
            "name": base.name + FULL_STATE_SUFFIX,
            "description": base.description + " (all states available, no observer)",
            "overrides": [*base.overrides, "controller.law.measurement=full_state"],
        }
    )
