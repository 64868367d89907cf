"""The in-process lockstep harness: the plant and the sampled law alternating in one process.

Per sample ``k`` (the same order the cross-process lockstep runs over the bus)::

    meas_k  = ADC(plant.sensors())                  # catalog "sensors" (+ "sensors_aux")
    cmd_k   = DAC(law.step(meas_k, setpoint))        # catalog "controls"
    plant.run_sample(cmd_k, T, tau)                  # old command for tau, then cmd_k

A/D and D/A quantization are the bus catalog's converters (``Catalog.quantize``, proven equal
to encode -> decode), so an offline run differs from a bus run only by what the bus and the
clock add.  This is ``rig simulate`` and the engine of scenarios, envelope and sweeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bus.catalog import Catalog
from bus.runtime.records import CsvLog
from config.bus_schema import BusConfig
from config.full_config import RigConfig
from config.scenario_catalog import Scenario, controller_config, plant_config
from flight_computer.factory import build_law
from flight_computer.sampling import (
    SAMPLE_COLUMNS,
    apply_dac,
    command_signals,
    measurement_of,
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
from plant_sim.sampling import TRUTH_COLUMNS, Diverged, run_sample, truth_row
from scripts.metrics import ResponseSummary, summarize

_SENSOR_SIGNALS = tuple(SENSOR_SIGNALS.values())
"""The sensor signals in state order (``Trajectory.measured``'s columns)."""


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
    steps = round((duration_s or scenario.duration_s) / period)

    rows = {name: [] for name in ("t", "truth", "measured", "commands", "saturated", "est", "int")}
    diverged = None
    for k in range(steps + 1):
        sensors = plant.sensors()
        for name, sigma in noise.items():
            sensors[name] += sigma * rng.standard_normal()
        measured = received_sensors(catalog, sensors, settings.measurement, quantize)
        command = law.step(measurement_of(measured, full_state), setpoint)
        if command.held or not all(map(math.isfinite, command_signals(command).values())):
            diverged = (f"t = {k * period:.3f} s: the control law's input or output is not "
                        f"finite (measured {measured})")
            break
        applied, flags = apply_dac(catalog, command, quantize)
        rows["t"].append(k * period)
        rows["truth"].append(plant.x.copy())
        rows["measured"].append([measured.get(s, np.nan) for s in _SENSOR_SIGNALS])
        rows["commands"].append([applied[n] for n in CHANNELS])
        rows["saturated"].append([n in flags for n in CHANNELS])
        rows["est"].append([command.state.alpha_hat, command.state.q_hat])
        rows["int"].append([command.state.x6, command.state.x7])
        if k == steps:
            break
        try:
            run_sample(plant, applied, period, delay, limits)
        except Diverged as exc:
            diverged = exc.message(None if exc.domain else (k + 1) * period, spaced=True)
            break
    return Trajectory(
        scenario=scenario, sample_time_s=period, trim_x=reference.x, trim_u=reference.u,
        setpoint=(setpoint.V_ref, setpoint.theta_ref), t=np.array(rows["t"]),
        truth=np.array(rows["truth"]), measured=np.array(rows["measured"]),
        commands=np.array(rows["commands"]), saturated=np.array(rows["saturated"], dtype=bool),
        estimates=np.array(rows["est"]), integrators=np.array(rows["int"]), diverged=diverged,
        options={"linear": linear, "sensor_noise": noise, "seed": seed, "quantize": quantize},
    )  # fmt: skip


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
) -> Trajectory:
    """The thesis's DEC-10 reference: plant and controller integrated together, no sampling.

    One RK4 step of h (:func:`plant_sim.integrator.rk4`) advances the aircraft and the
    continuous controller (integrators and observer,
    :class:`~flight_computer.continuous.ContinuousController`) at once; no converters.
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
    z = np.concatenate([plant.x, controller.initial_state(measure(plant.x))])
    rows: dict[str, list] = {name: [] for name in ("t", "x", "cmd", "sat", "est", "int")}
    diverged = None
    for i in range(steps + 1):
        k1, cmd = rates(z)
        if i % per_record == 0:
            rows["t"].append(i * h)
            rows["x"].append(z[:5].copy())
            rows["cmd"].append([cmd.elevator_rad, cmd.flap_rad, cmd.throttle])
            rows["sat"].append([n in cmd.saturated for n in CHANNELS])
            rows["est"].append([cmd.state.alpha_hat, cmd.state.q_hat])
            rows["int"].append([cmd.state.x6, cmd.state.x7])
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
    truth = np.array(rows["x"])
    return Trajectory(
        scenario=scenario, sample_time_s=per_record * h, trim_x=reference.x, trim_u=reference.u,
        setpoint=(setpoint.V_ref, setpoint.theta_ref), t=np.array(rows["t"]), truth=truth,
        measured=truth.copy(), commands=np.array(rows["cmd"]),
        saturated=np.array(rows["sat"], dtype=bool), estimates=np.array(rows["est"]),
        integrators=np.array(rows["int"]), diverged=diverged, options={"continuous": True},
    )  # fmt: skip
