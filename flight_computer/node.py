"""The flight-computer process (the PDP-11): the sampled law against the wall clock or in lockstep.

Real time
    Waits for the plant's sensor frames, sends ``sync``/``start`` until the plant's
    ``heartbeat`` says *running*, and takes that heartbeat's arrival as ``t0``.  Sample ``k``
    is due at ``t0 + k T`` (:class:`bus.runtime.clock.DeadlineClock`): it takes the newest
    sensor frame (recording its age; older than ``rig.sensor_stale_periods`` publication
    periods is *stale* and recorded as an event), runs the law, waits the computation delay tau (to
    ``t0 + k T + tau``) and sends the ``controls`` frame through the D/A.  At the end it
    sends ``sync``/``stop``.  After a stall it does not replay the samples it missed: they
    are skipped, counted as overruns and recorded, and the law runs once at the next
    deadline with its integrators held over the gap (:meth:`FlightComputerNode.run_realtime`).
Lockstep
    :class:`bus.lockstep.LockstepClient`: ``meas_0`` from the start handshake, then per
    sample ``cmd_k = law.step(meas_k)``, ``meas_{k+1} = exchange(k, cmd_k)`` -- exactly the
    in-process harness's order, so the records match it bit for bit.

Design
    The node never designs: it does not import the plant model (at run time the flight
    computer knows the aircraft only through the bus; ``tests/test_layers.py`` checks it).
    It runs the law of a stored design, ``--design FILE``, written by
    ``rig design --save FILE`` (or by ``rig up``, which designs before it starts the
    processes and puts ``design.json`` in the run directory);
    see :mod:`flight_computer.design_store`.  A design made for other
    settings than the node's (the sample time, the aircraft, the controller weights, ...) is
    refused with the differing keys.

Records: ``fc.csv`` (the harness's columns plus, in real time, the sample's monotonic time,
jitter, sensor age, staleness, the controls frame's alive counter and its send time),
``clock.csv`` (real time: the clock exchanges with the plant), ``fc_events.csv``,
``bus_fc.log`` and ``fc_status.json``.

The control-latency figure (sample to plant application) is measured by matching the
plant's ``controls_rx.csv`` (alive counter, arrival and application on the plant's
``CLOCK_MONOTONIC``) to this node's ``fc.csv`` rows (counter, sample and send time on its
own): every ``bus.clock_sync.period_s`` the node sends a ``clock`` request, the plant
answers with its receive and transmit stamps, and the judge estimates the offset between the
two clocks from ``clock.csv`` (:mod:`bus.runtime.clock_offset`), so the figure holds on two
hosts as on one.

The node is :class:`bus.runtime.node_base.NodeBase` (records, status, signals, run end) plus
its sampling; a sample's flight-computer half is :mod:`flight_computer.sampling`'s.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping
from pathlib import Path

from bus.catalog import NODE_STATES, NODES, SYNC_KINDS, sensor_frames
from bus.flood import START_RESEND_S
from bus.lockstep import LockstepClient
from bus.runtime.clock import GIL_SWITCH_INTERVAL_S, NS
from bus.runtime.node_base import NodeBase
from bus.runtime.paced_loop import Tick
from bus.runtime.run_end import RunFinished
from bus.runtime.stats import LatenessStats
from bus.transport import Transport
from config.errors import ConfigError, HilrigError
from config.full_config import RigConfig
from config.scenario_catalog import Scenario, controller_config
from config.verdicts import Verdict
from flight_computer.clock_client import CLOCK_COLUMNS, ClockClient
from flight_computer.design_store import DESIGN_HINT, law_from_document, read_design
from flight_computer.sampling import (
    SAMPLE_COLUMNS,
    law_sample,
    measurement_of,
    sample_row,
    setpoint_of,
)
from flight_computer.sensor_watch import SensorWatch
from flight_computer.setpoint_intake import SETPOINT_COLUMNS, SetpointIntake
from flight_computer.signals import CHANNELS, Command

REALTIME_COLUMNS = ("sample_mono_s", "jitter_s", "overrun", "sensor_age_s", "stale", "counter",
                    "sent_mono_s", "skipped")
"""``fc.csv``'s real-time columns (``overrun``: deadlines missed before this sample ran,
``skipped``: samples skipped before it; both 0 normally; empty in lockstep)."""
FC_COLUMNS = (*SAMPLE_COLUMNS, *REALTIME_COLUMNS)
"""Flight-computer record: every run's columns (:data:`flight_computer.sampling.SAMPLE_COLUMNS`),
then the real-time ones."""
HOLD_AFTER_S = 1.0
"""Real time: with sensors older than this (the plant is gone or its frames are), the law is
not stepped (its integrators would wind up on a stale measurement) and no command is sent
(the plant's watchdog takes over); once sensors are fresh again the law is reset from them."""


class FlightComputerNode(NodeBase):
    """The flight-computer process's state and loops.

    Parameters
    ----------
    cfg : RigConfig
    scenario : Scenario
    run_dir : path
    duration_s : float
        Simulated time: samples ``k = 0 .. round(duration / T)``.
    stop : threading.Event, optional
    design : path or mapping
        The stored design (``rig design --save``): a file or a :func:`design_document`.
        Required: the node does not design (it never imports the plant model).
    rejoin : bool
        The plant is already flying (a restarted flight computer): the law is reset with
        the first sample's measurements (``ControlLaw.reset(measurement)``: integrators at
        zero, the observer started at the measured state) and an event says so.

    Raises
    ------
    ConfigError
        No design, or one made for other settings (see :func:`law_from_document`).
    """

    role = "flight_computer"
    retry_open = False

    def __init__(self, cfg: RigConfig, scenario: Scenario, run_dir: str | Path,
                 duration_s: float, stop: threading.Event | None = None,
                 design: str | os.PathLike | Mapping | None = None,
                 rejoin: bool = False) -> None:
        ctrl = controller_config(cfg, scenario)
        if design is None:
            raise ConfigError(f"flight computer: no controller design given (--design FILE); "
                              f"the node does not design, it never imports the plant model: "
                              f"{DESIGN_HINT}")
        if isinstance(design, Mapping):
            law = law_from_document(design, ctrl)
        else:
            law = law_from_document(read_design(design), ctrl, str(design))
        super().__init__(cfg, run_dir, "fc", stop, bus=ctrl.bus)
        self.law = law
        self.rejoin = rejoin
        self.settings = ctrl.controller.law
        self.setpoints = SetpointIntake(setpoint_of(self.law.design.trim_x, scenario),
                                        cfg.telemetry.envelope)
        self.T = self.period_s = self.settings.sample_time_s
        self.tau = self.settings.computation_delay_s
        self._tau_ns = round(self.tau * NS)
        self.full_state = self.settings.measurement == "full_state"
        self.frames = sensor_frames(self.settings.measurement)
        self.steps = round(duration_s / self.T)
        publish = cfg.rig.sensor_every_steps * cfg.simulation.plant_step_s
        self.sensors = SensorWatch(self.frames, cfg.rig.sensor_stale_periods * publish,
                                   cfg.bus.lockstep.peer_timeout_s)
        self.lateness = LatenessStats(self.T)
        self.skipped_samples = 0
        self.gaps = 0
        self.wall_s: float | None = None
        self.retries_used = 0
        self._started: float | None = None  # real time: the start handshake's end
        self._plant_state: int | None = None
        self._running_at: float | None = None
        self._last_command: dict = {}
        self.bus_every = max(1, round(1.0 / (cfg.telemetry.bus_rate_hz * self.T)))
        self._last_step: tuple | None = None  # (command, applied, saturated) of the last step
        self._holding = False
        self.log = self.add_log("fc.csv", FC_COLUMNS, text=("saturated",))
        self.clock = ClockClient(cfg.bus.clock_sync.period_s, self.T,
                                 cfg.simulation.plant_step_s)
        self.clock_log = None  # clock.csv, real time only
        self.setpoint_log = self.add_log("setpoints.csv", SETPOINT_COLUMNS, text=("reason",))

    # ------------------------------------------------------------------ records
    def _row(self, values: dict, command: Command, applied: dict, saturated: frozenset,
             realtime: dict | None = None) -> None:
        state = command.state
        self.writer.submit_batched(self.log.write, [
            *sample_row(self.k * self.T, self.k, values, (state.alpha_hat, state.q_hat),
                        (state.x6, state.x7), [applied[name] for name in CHANNELS], saturated),
            *([realtime[c] for c in REALTIME_COLUMNS] if realtime
              else [""] * len(REALTIME_COLUMNS)),
        ])
        self._last_command = applied

    def status(self) -> dict:
        """The node's figures: samples, staleness, gaps, lockstep retries, last controls."""
        return {
            "samples_planned": self.steps + 1, "controls": self._last_command,
            "stale_samples": self.sensors.stale_samples,
            "stale_limit_s": self.sensors.stale_limit_s,
            "skipped_samples": self.skipped_samples, "gaps": self.gaps,
            "wall_s": self.wall_s, "retries_used": self.retries_used,
            "clock": self.clock.status(),
        }

    # ------------------------------------------------------------------ receive
    def on_frame(self, frame, timestamp: float) -> None:
        """Keep the newest sensor frames, a set point, the plant's state and its clock
        answers."""
        if frame.name in self.frames:
            self.sensors.receive(frame.name, frame.values, timestamp)
        elif frame.name == "setpoint":
            self.setpoints.receive(frame.values)
        elif frame.name == "clock" and frame.values["node"] == NODES["plant"]:
            self._clock_answer(frame.values, timestamp)
        elif frame.name == "heartbeat" and frame.values["node"] == NODES["plant"]:
            self._plant_state = frame.values["state"]
            if frame.values["state"] == NODE_STATES["running"] and self._running_at is None:
                self._running_at = timestamp

    # ------------------------------------------------------------------ clock offset
    def _ask_clock(self, transport: Transport) -> None:
        """Send a clock request (``t1``: just before the send)."""
        transport.send(self.encoder.encode("clock", self.clock.request(time.monotonic())))

    def _clock_answer(self, values: dict, arrival_s: float) -> None:
        """A piece of the plant's answer; a completed exchange becomes a ``clock.csv`` row."""
        row = self.clock.answer(values, arrival_s)
        if row is not None and self.clock_log is not None:
            self.writer.submit_batched(self.clock_log.write, row)

    # ------------------------------------------------------------------ real time
    def await_start(self, transport: Transport) -> int:
        """The handshake: t0 [ns], the arrival of the plant's first *running* heartbeat (the
        initial set point's row then)."""
        deadline = time.monotonic() + self.cfg.rig.start_timeout_s
        while not self.sensors.heard_all():
            if self.stop.is_set():
                raise RunFinished(Verdict.STOPPED, "stopped before the plant was heard")
            if time.monotonic() > deadline:
                raise RunFinished(Verdict.ABORTED, f"no sensor frames from the plant within "
                                                 f"{self.cfg.rig.start_timeout_s} s")
            self.drain(transport, 0.05)
        start = {"kind": SYNC_KINDS["start"], "node": NODES["flight_computer"]}
        while self._running_at is None:
            if self.stop.is_set():
                raise RunFinished(Verdict.STOPPED, "stopped during the start handshake")
            if time.monotonic() > deadline:
                raise RunFinished(Verdict.ABORTED, "the plant did not start")
            transport.send(self.encoder.encode("sync", start))
            resend = time.monotonic() + START_RESEND_S
            while self._running_at is None and time.monotonic() < resend:
                self.drain(transport, 0.01)
        self.event("start", "plant running")
        t0 = round(self._running_at * NS)
        self._started = time.monotonic()
        self.writer.submit(self.setpoint_log.write, self.setpoints.initial_row(t0 / NS))
        return t0

    def _take_setpoint(self, sample_s: float) -> None:
        """Apply or refuse a received set point at this sample
        (:meth:`SetpointIntake.take`): its event and ``setpoints.csv`` row."""
        taken = self.setpoints.take(self.k * self.T, self.k, sample_s)
        if taken is not None:
            kind, detail, row = taken
            self.event(kind, detail)
            self.record(self.setpoint_log, row)

    def _publish_state(self, transport: Transport, command: Command, age: float,
                       saturated: frozenset) -> None:
        """The low-rate frames for the telemetry bridge: set point in force, estimates,
        health."""
        state = command.state
        transport.send(self.encoder.encode("fc_state", {
            "airspeed_ft_s": self.setpoints.setpoint.V_ref,
            "pitch_rad": self.setpoints.setpoint.theta_ref,
            "sensor_age_ms": min(255, round(age * 1e3))}))
        transport.send(self.encoder.encode("fc_estimate", {
            "alpha_rad": state.alpha_hat, "pitch_rate_rad_s": state.q_hat}))
        self.send_health(transport, "flight_computer", bool(saturated))

    def _skipped(self, k: int, skipped: int) -> None:
        """Record a gap: ``skipped`` samples before sample ``k`` were not run."""
        self.skipped_samples += skipped
        self.gaps += 1
        self.event("samples_skipped", f"{skipped} sample(s) missed ({skipped * self.T:.3f} s, "
                                      f"k={k - skipped}..{k - 1}) and skipped; the law runs "
                                      f"once at k={k}, integrators held over the gap")

    def run_realtime(self, transport: Transport) -> None:
        """Sample on absolute deadlines until the duration or a stop (see the module): the
        base's loop (:meth:`~bus.runtime.paced_loop.PacedLoop.run_paced`, skipping the
        deadlines a stall left a period behind) with :meth:`await_start` and :meth:`on_tick`.
        """
        self.clock_log = self.add_log("clock.csv", CLOCK_COLUMNS)
        self.freeze_heap()
        self.measure_floor()
        self.guard_floods(self.T)
        try:
            self.run_paced(transport, self.T, wait=self.cfg.rig.scheduling.flight_computer_wait,
                           last_k=self.steps, skip_missed=True,
                           end_reason=f"{self.steps + 1} samples",
                           switch_interval_s=GIL_SWITCH_INTERVAL_S)
        except RunFinished as end:
            if end.verdict == Verdict.COMPLETED:
                self.wall_s = time.monotonic() - self._started
            raise

    def on_tick(self, transport: Transport, tick: Tick) -> None:
        """Sample ``k``: the newest sensors, the law (or its hold), the computation delay, the
        ``controls`` frame, its row; the low-rate frames and a clock request when due."""
        k, skipped = tick.k, tick.skipped
        if skipped:
            self._skipped(k, skipped)
        deadline, sample_s = tick.deadline_ns, tick.start_s
        values, age = self.sensors.newest(sample_s)
        news = self.sensors.check(age)
        if news is not None:
            self.event(*news)
        self.sensors.check_silence(age, k * self.T)
        if (k == 0 and self.rejoin) or (self._holding and age <= HOLD_AFTER_S):
            self.law.reset(measurement_of(values, self.full_state))
            self.event("rejoin" if k == 0 else "resync",
                       f"observer initialized from measurements "
                       f"V={values['airspeed_ft_s']:.2f} theta={values['pitch_rad']:+.4f} "
                       f"H={values['altitude_ft']:.1f}")
            self._holding = False
        timing = {"sample_mono_s": sample_s, "jitter_s": tick.late_s, "sensor_age_s": age,
                  "overrun": tick.missed, "skipped": skipped}
        if age > HOLD_AFTER_S and self._last_step is not None:
            if not self._holding:
                self._holding = True
                self.event("hold", f"sensors {age:.2f} s old (> {HOLD_AFTER_S} s): law "
                                   f"held, no commands sent")
            self._row(values, *self._last_step, {**timing, "stale": 1, "counter": "",
                                                 "sent_mono_s": ""})
            return
        if self.setpoints.waiting is not None:
            self._take_setpoint(sample_s)
        command, applied, saturated = law_sample(self.law, self.catalog, values,
                                                 self.setpoints.setpoint, self.full_state,
                                                 k * self.T)
        self._last_step = (command, applied, saturated)
        tau_ns = self._tau_ns
        if tau_ns:
            self.wait_until(deadline + tau_ns)
        frame = self.encoder.encode("controls", applied)
        transport.send(frame)
        self._row(values, command, applied, saturated, {
            **timing, "stale": int(age > self.sensors.stale_limit_s), "counter": frame.counter,
            "sent_mono_s": time.monotonic()})
        if k % self.bus_every == 0:
            self._publish_state(transport, command, age, saturated)
        if self.clock.due(k, self.steps):  # at its phase (flight_computer.clock_client)
            self.wait_until(deadline + tau_ns + self.clock.phase_ns())
            self._ask_clock(transport)

    # ------------------------------------------------------------------ lockstep
    def run_lockstep(self, transport: Transport) -> None:
        """The harness's sample order over the bus (see the module)."""
        self.enter_lockstep(self.T)
        ls = self.cfg.bus.lockstep
        client = LockstepClient(transport, self.catalog, self.frames, ls.timeout_s, ls.retries)
        self.decoder = client.decoder
        transport.wait_connected(self.cfg.rig.start_timeout_s)
        # the status (and the flush of the records) on the wall clock, as in real time: per
        # simulated period it would cost a status file and an fsync every few steps
        status_period = self.cfg.rig.status_period_s
        monotonic = time.monotonic
        started = monotonic()
        next_status = started
        try:
            values = client.start()
            for k in range(self.steps + 1):
                self.k = k
                sample = law_sample(self.law, self.catalog, values, self.setpoints.setpoint,
                                    self.full_state, k * self.T)
                if self.k == self.steps or self.stop.is_set():
                    self._row(values, *sample)
                    break

                def records(values=values, sample=sample) -> None:
                    # sample k's row (and the status) while the plant integrates
                    nonlocal next_status
                    self._row(values, *sample)
                    now = monotonic()
                    if now >= next_status:
                        next_status = now + status_period
                        self.wall_s = now - started
                        self.write_status()

                values = client.exchange(self.k, sample[1], records)
        finally:
            self.retries_used = client.retries_used
            self.wall_s = time.monotonic() - started
        client.stop()
        if self.stop.is_set():
            raise self.stopped()
        raise RunFinished(Verdict.COMPLETED, f"{self.steps + 1} samples")

    # ------------------------------------------------------------------ entry
    def main(self, transport: Transport, lockstep: bool) -> None:
        """Lockstep, or real time ending with the ``sync``/``stop`` frame."""
        self.schedule(self.cfg.rig.scheduling.flight_computer_cpus, lockstep)
        if lockstep:
            self.run_lockstep(transport)
            return
        try:
            self.run_realtime(transport)
        finally:
            self._send_stop(transport)

    def _send_stop(self, transport: Transport) -> None:
        stop = {"kind": SYNC_KINDS["stop"], "node": NODES["flight_computer"]}
        for _ in range(3):
            try:
                transport.send(self.encoder.encode("sync", stop))
            except HilrigError:
                return
