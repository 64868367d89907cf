"""The in-process lockstep harness: the plant and the sampled law alternating in one process.

Per sample ``k`` (the same order the cross-process lockstep runs over the bus)::

    meas_k  = ADC(plant.sensors())                  # catalog "sensors" (+ "sensors_aux")
    cmd_k   = DAC(law.step(meas_k, setpoint))        # catalog "controls"
    plant.run_sample(cmd_k, T, tau)                  # old command for tau, then cmd_k

A/D and D/A quantization are the bus catalog's converters (``Catalog.quantize``, proven equal
to encode -> decode), so an offline run differs from a bus run only by what the bus and the
clock add.  This is ``rig simulate`` and the engine of scenarios, envelope and sweeps.

A run holds its samples in arrays allocated once, so its memory is bounded by its length,
which :data:`MAX_SAMPLES` limits.  A stop signal (SIGINT, SIGTERM, SIGHUP) is taken between
two samples, never inside the compiled integrator: the run ends there, with
``Trajectory.interrupted`` naming the signal (``keep_partial``), or raises
:class:`~bus.runtime.signals.Interrupted`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bus.catalog import Catalog
from bus.runtime.records import CsvLog
from bus.runtime.signals import Interrupted, StopSignals
from config.bus_schema import BusConfig
from config.errors import ConfigError, Diverged
from config.full_config import RigConfig
from config.scenario_catalog import Scenario, controller_config, plant_config
from flight_computer.factory import build_law
from flight_computer.sampling import (
    SAMPLE_COLUMNS,
    law_sample,
    received_sensors,
    sample_row,
    setpoint_of,
)
from flight_computer.signals import CHANNELS, Measurement
from plant_sim.errors import ModelDomainError
from plant_sim.integrator import rk4
from plant_sim.linear_plant import LinearPlant
from plant_sim.plant import SENSOR_SIGNALS, DivergenceBounds, Plant, divergence
from plant_sim.plant_factory import build_plant, design_trim
from plant_sim.sampling import TRUTH_COLUMNS, run_sample, truth_row
from scripts.offline.metrics import ResponseSummary, summarize

_SENSOR_SIGNALS = tuple(SENSOR_SIGNALS.values())
"""The sensor signals in state order (``Trajectory.measured``'s columns)."""
MAX_SAMPLES = 1_000_000
"""Most samples one offline run records (``rig simulate``/``rig scenario --duration``); a
longer run is refused before it starts (:func:`sample_count`)."""


def sample_count(duration_s: float, period_s: float, what: str = "--duration") -> int:
    """Samples of a run of ``duration_s`` at ``period_s``; refused above :data:`MAX_SAMPLES`.

    Raises
    ------
    ConfigError
        Naming the duration, the sample time and the limit.
    """
    steps = round(duration_s / period_s)
    if steps + 1 > MAX_SAMPLES:
        raise ConfigError(
            f"{what} = {duration_s:g} s: {steps + 1} samples of {period_s:g} s, above the "
            f"offline harness's limit MAX_SAMPLES = {MAX_SAMPLES} samples "
            f"({(MAX_SAMPLES - 1) * period_s:g} s at this sample time)")
    return steps


@dataclass
class Trajectory:
    """One closed-loop run, sampled at the law's instants ``t_k = k T``.

    Attributes
    ----------
    truth : ndarray (N, 5)
        True state ``[alpha, V, theta, q, H]`` at each sample.
    measured : ndarray (N, 5)
        What the flight computer received (quantized; NaN for unmeasured states).
    commands : ndarray (N, 3)
        Command computed at each sample (elevator, flap deviations; throttle absolute).
    saturated : ndarray of bool (N, 3)
        Channels saturated by the law or by the D/A's full scale.
    estimates : ndarray (N, 2)
        The law's alpha and q (estimated, or measured in full-state mode).
    integrators : ndarray (N, 2)
        x6 [ft], x7 [rad s].
    """

    scenario: Scenario
    sample_time_s: float
    trim_x: np.ndarray
    trim_u: np.ndarray
    setpoint: tuple[float, float]
    t: np.ndarray
    truth: np.ndarray
    measured: np.ndarray
    commands: np.ndarray
    saturated: np.ndarray
    estimates: np.ndarray
    integrators: np.ndarray
    diverged: str | None = None
    options: dict = field(default_factory=dict)
    interrupted: str | None = None
    """The stop signal that ended the run early (``keep_partial``), else ``None``."""

    def control_deviation(self) -> np.ndarray:
        """Commands minus trim (throttle included), shape (N, 3)."""
        deviation = self.commands.copy()
        deviation[:, 2] -= self.trim_u[2]
        return deviation

    def summary(self, cfg: RigConfig) -> ResponseSummary:
        """Settling, overshoot, control use, growth rate and verdict of this run."""
        return summarize(
            self.t, self.truth, self.setpoint, self.control_deviation(), self.saturated,
            cfg.simulation.response, self.diverged,
        )  # fmt: skip

    def write_csv(self, directory: str | Path) -> None:
        """``truth.csv`` and ``fc.csv`` in the run-record format."""
        directory = Path(directory)
        deviation = self.control_deviation()
        with CsvLog(directory / "truth.csv", TRUTH_COLUMNS) as log:
            for k, t in enumerate(self.t):
                log.write(truth_row(t, self.truth[k], (*deviation[k, :2], self.commands[k, 2])))
        with CsvLog(directory / "fc.csv", SAMPLE_COLUMNS, text=("saturated",)) as log:
            for k, t in enumerate(self.t):
                flags = frozenset(n for n, s in zip(CHANNELS, self.saturated[k], strict=True) if s)
                measured = dict(zip(_SENSOR_SIGNALS, self.measured[k], strict=True))
                log.write(sample_row(t, k, measured, self.estimates[k], self.integrators[k],
                                     self.commands[k], flags))


def simulate(
    cfg: RigConfig,
    scenario: Scenario,
    duration_s: float | None = None,
    linear: bool = False,
    sensor_noise: dict[str, float] | None = None,
    seed: int = 0,
    quantize: bool = True,
    law=None,
    keep_partial: bool = False,
) -> Trajectory:
    """Run ``scenario`` in lockstep in this process.

    Parameters
    ----------
    cfg : RigConfig
        Base config (``--set`` already applied); the scenario's overrides are added.
    duration_s : float, optional
        Simulated time (default: the scenario's).
    linear : bool
        Integrate the linearized plant instead of the nonlinear one.
    sensor_noise : dict, optional
        Gaussian noise standard deviation per sensor signal (``airspeed_ft_s``, ...), added
        before the A/D converter.
    seed : int
        Seed of the noise generator.
    quantize : bool
        Apply the A/D and D/A converters (``False``: ideal converters, for comparison).
    law : object, optional
        A law with ``step(measurement, setpoint) -> Command`` to run instead of the one the
        config designs (a gain-scheduled law, for instance); its settings must match the
        config's ``controller.law`` sample time and delay.
    keep_partial : bool
        A stop signal ends the run at the sample reached and returns it (``interrupted``
        set); else :class:`~bus.runtime.signals.Interrupted` is raised.

    Raises
    ------
    ConfigError
        More than :data:`MAX_SAMPLES` samples.
    """
    ctrl_cfg = controller_config(cfg, scenario)
    law = law if law is not None else build_law(ctrl_cfg)
    settings = ctrl_cfg.controller.law
    period = settings.sample_time_s
    delay = settings.computation_delay_s
    full_state = settings.measurement == "full_state"
    plant = _plant(cfg, scenario, linear)
    catalog = converters(ctrl_cfg.bus)
    reference = design_trim(cfg, scenario)
    setpoint = setpoint_of(reference.x, scenario)
    rng = np.random.default_rng(seed)
    noise = sensor_noise or {}
    limits = DivergenceBounds.of(plant_config(cfg, scenario).simulation.divergence)
    steps = sample_count(duration_s or scenario.duration_s, period)
    rows = _Rows(steps + 1, {"truth": 5, "measured": 5, "commands": 3, "saturated": 3,
                             "est": 2, "int": 2})
    diverged = None
    with StopSignals() as stops:
        for k in range(steps + 1):
            if k and stops.received:
                break
            sensors = plant.sensors()
            for name, sigma in noise.items():
                sensors[name] += sigma * rng.standard_normal()
            measured = received_sensors(catalog, sensors, settings.measurement, quantize)
            try:
                command, applied, flags = law_sample(law, catalog, measured, setpoint,
                                                     full_state, k * period, quantize)
                rows.add(k * period, truth=plant.x,
                         measured=[measured.get(s, np.nan) for s in _SENSOR_SIGNALS],
                         commands=[applied[n] for n in CHANNELS],
                         saturated=[n in flags for n in CHANNELS],
                         est=[command.state.alpha_hat, command.state.q_hat],
                         int=[command.state.x6, command.state.x7])
                if k < steps:
                    run_sample(plant, applied, period, delay, limits)
            except Diverged as exc:  # the law's command, or the plant's bounds or domain
                diverged = exc.message(spaced=True)
                break
    interrupted = _interruption(stops, keep_partial)
    return Trajectory(
        scenario=scenario, sample_time_s=period, trim_x=reference.x, trim_u=reference.u,
        setpoint=(setpoint.V_ref, setpoint.theta_ref), t=rows.t(), truth=rows["truth"],
        measured=rows["measured"], commands=rows["commands"],
        saturated=rows["saturated"].astype(bool), estimates=rows["est"],
        integrators=rows["int"], diverged=diverged, interrupted=interrupted,
        options={"linear": linear, "sensor_noise": noise, "seed": seed, "quantize": quantize},
    )  # fmt: skip


class _Rows:
    """A run's samples in arrays allocated once (``n`` rows; :meth:`add` fills the next)."""

    def __init__(self, n: int, widths: dict[str, int]) -> None:
        self._t = np.empty(n)
        self._columns = {name: np.empty((n, width)) for name, width in widths.items()}
        self.n = 0

    def add(self, t: float, **values) -> None:
        """Record one sample."""
        self._t[self.n] = t
        for name, value in values.items():
            self._columns[name][self.n] = value
        self.n += 1

    def t(self) -> np.ndarray:
        """The sample times recorded."""
        return self._t[: self.n]

    def __getitem__(self, name: str) -> np.ndarray:
        return self._columns[name][: self.n]


def _interruption(stops: StopSignals, keep_partial: bool) -> str | None:
    """The signal that ended a run (``keep_partial``), or raise it as
    :class:`~bus.runtime.signals.Interrupted`."""
    if stops.received and not keep_partial:
        raise Interrupted(stops.first)
    return stops.first


_CATALOGS: dict[str, Catalog] = {}


def converters(bus: BusConfig) -> Catalog:
    """The catalog of ``bus`` (its A/D and D/A converters), built once per process."""
    key = bus.model_dump_json()
    if key not in _CATALOGS:
        _CATALOGS.clear()
        _CATALOGS[key] = Catalog.from_config(bus)
    return _CATALOGS[key]


def _plant(cfg: RigConfig, scenario: Scenario, linear: bool) -> Plant:
    plant = build_plant(cfg, scenario)
    if not linear:
        return plant
    from plant_sim.trim import trim

    physics = plant_config(cfg, scenario)
    own = trim(physics.aircraft, physics.flight_condition)
    return LinearPlant(
        params=plant.params, x=plant.x, trim_u=plant.trim_u, step_s=plant.step_s,
        disturbance=plant.disturbance, point_x=own.x, point_u=own.u,
    )  # fmt: skip


def simulate_continuous(
    cfg: RigConfig,
    scenario: Scenario,
    duration_s: float | None = None,
    record_every_s: float = 0.05,
    keep_partial: bool = False,
) -> Trajectory:
    """The thesis's DEC-10 reference: plant and controller integrated together, no sampling.

    One RK4 step of h (:func:`plant_sim.integrator.rk4`) advances the aircraft and the
    continuous controller (integrators and observer,
    :class:`~flight_computer.continuous.ContinuousController`) at once; no converters.
    Signals and ``keep_partial`` as for :func:`simulate`; at most :data:`MAX_SAMPLES` records.
    """
    from flight_computer.continuous import ContinuousController
    from flight_computer.lqr_design import design_controller
    from plant_sim.model import derivatives

    ctrl_cfg = controller_config(cfg, scenario)
    controller = ContinuousController(design_controller(ctrl_cfg), ctrl_cfg.controller.law)
    plant = build_plant(cfg, scenario)
    reference = design_trim(cfg, scenario)
    setpoint = setpoint_of(reference.x, scenario)
    limits = plant_config(cfg, scenario).simulation.divergence

    def measure(x):
        return Measurement(V=x[1], theta=x[2], H=x[4], alpha=x[0], q=x[3])

    def rates(z):
        x, c = z[:5], z[5:]
        meas = measure(x)
        cmd = controller.output(c, meas, setpoint)
        u = plant.trim_u + np.array(
            [cmd.elevator_rad, cmd.flap_rad, cmd.throttle - plant.trim_u[2]]
        )
        xdot = derivatives(x, u, plant.params, plant.disturbance)
        return np.concatenate([xdot, controller.derivatives(c, meas, setpoint, cmd)]), cmd

    h = plant.step_s
    per_record = max(1, round(record_every_s / h))
    steps = round((duration_s or scenario.duration_s) / h)
    sample_count(steps * h, per_record * h)
    z = np.concatenate([plant.x, controller.initial_state(measure(plant.x))])
    rows = _Rows(steps // per_record + 1, {"x": 5, "cmd": 3, "sat": 3, "est": 2, "int": 2})
    diverged = None
    with StopSignals() as stops:
        for i in range(steps + 1):
            if i and stops.received:
                break
            k1, cmd = rates(z)
            if i % per_record == 0:
                rows.add(i * h, x=z[:5], cmd=[cmd.elevator_rad, cmd.flap_rad, cmd.throttle],
                         sat=[n in cmd.saturated for n in CHANNELS],
                         est=[cmd.state.alpha_hat, cmd.state.q_hat],
                         int=[cmd.state.x6, cmd.state.x7])
            if i == steps:
                break
            try:
                z = rk4(lambda state: rates(state)[0], z, h, k1)
            except ModelDomainError as exc:
                diverged = f"model domain left at t = {i * h:.3f} s: {exc}"
                break
            reason = divergence(z[:5], limits)
            if reason:
                diverged = f"t = {(i + 1) * h:.3f} s: {reason}"
                break
    interrupted = _interruption(stops, keep_partial)
    truth = rows["x"]
    return Trajectory(
        scenario=scenario, sample_time_s=per_record * h, trim_x=reference.x, trim_u=reference.u,
        setpoint=(setpoint.V_ref, setpoint.theta_ref), t=rows.t(), truth=truth,
        measured=truth.copy(), commands=rows["cmd"],
        saturated=rows["sat"].astype(bool), estimates=rows["est"],
        integrators=rows["int"], diverged=diverged, interrupted=interrupted,
        options={"continuous": True},
    )  # fmt: skip
