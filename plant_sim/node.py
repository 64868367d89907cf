"""The plant process (the AD-5): the aircraft integrated against the wall clock or in lockstep.

Real time
    After the flight computer's ``sync``/``start`` frame, RK4 step ``k`` (of h) is due at
    ``t0 + k h`` on the monotonic clock (:class:`bus.runtime.clock.DeadlineClock`).  At each step
    the plant applies the newest ``controls`` frame received (zero-order hold from its
    arrival, quantized to the step boundary), checks the watchdog and divergence, publishes
    ``sensors`` (and ``sensors_aux``) through the A/D every ``rig.sensor_every_steps`` steps,
    writes one truth row (with the step's lateness) and integrates one step.  Before the
    start it publishes the initial state every 10 ms, so the flight computer can sample it.
Lockstep
    :class:`bus.lockstep.LockstepServer`: each request runs ``Plant.run_sample(command, T,
    tau)`` -- the in-process harness's sample semantics -- and answers with the sensors.

Records (in the run directory, flushed as they go): ``truth.csv``, ``controls_rx.csv``
(real time: each control frame's arrival and application), ``plant_events.csv``,
``bus_plant.log`` and ``plant_status.json`` (rewritten every ``rig.status_period_s``; the
final one has ``"final": true``).

The node is :class:`bus.runtime.node_base.NodeBase` (records, status, signals, run end) plus
its watchdog, hold and stepping; a sample's plant half is :mod:`plant_sim.sampling`'s.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from pathlib import Path

import numpy as np

from bus.catalog import CLOCK_KINDS, NODE_STATES, NODES, SYNC_KINDS, sensor_frames
from bus.flood import ARMED_PUBLISH_S
from bus.lockstep import LockstepServer
from bus.runtime.clock import GIL_SWITCH_INTERVAL_S, NS
from bus.runtime.clock_offset import answer_words, low_word
from bus.runtime.node_base import NodeBase
from bus.runtime.paced_loop import Tick
from bus.runtime.records import read_csv
from bus.runtime.run_end import RunFinished
from bus.runtime.signals import signal_name
from bus.runtime.stats import LatenessStats
from bus.transport import Transport
from config.errors import HilrigError
from config.full_config import RigConfig
from config.rig_schema import check_realtime_step
from config.scenario_catalog import Scenario, controller_config, plant_config
from config.verdicts import Verdict
from plant_sim.errors import Diverged
from plant_sim.model import STATE_NAMES
from plant_sim.plant import DivergenceBounds, Plant
from plant_sim.plant_factory import build_plant
from plant_sim.sampling import (
    TRUTH_COLUMNS,
    apply_controls,
    check_bounds,
    run_sample,
    step,
    truth_row,
)

REALTIME_COLUMNS = ("k", "lateness_s", "overrun", "mono_s")
"""``truth.csv``'s columns after every run's: the step index and (real time) the step's
lateness, whether its deadline was missed (:mod:`bus.runtime.clock`) and its monotonic
start."""
TRUTH_RECORD_COLUMNS = (*TRUTH_COLUMNS, *REALTIME_COLUMNS)
"""The node's truth record: every run's columns (:data:`plant_sim.sampling.TRUTH_COLUMNS`),
then :data:`REALTIME_COLUMNS`."""
RX_COLUMNS = ("t", "k", "counter", "rx_mono_s", "applied_mono_s", "elevator_rad", "flap_rad",
              "throttle")


class PlantNode(NodeBase):
    """The plant process's state and loops.

    Parameters
    ----------
    cfg : RigConfig
        The run's configuration (``--set`` applied; the scenario adds its own overrides).
    scenario : Scenario
    run_dir : path
        Where the records go.
    duration_s : float or None
        Simulated time after which the plant stops on its own (``None``: until stopped).
        In real time the plant waits ``rig.stop_grace_s`` longer for the flight computer's
        stop frame.
    stop : threading.Event, optional
        Set (e.g. by SIGTERM) to end the run cleanly.
    resume : path, optional
        A restarted plant (``rig soak --kill-plant``): the truth record of the plant before
        it; the aircraft starts from its last state and controls, and the real-time loop
        starts at once, without the flight computer's start (it is already sampling).
    supervised : bool
        ``rig up`` bounds the flight computer's start (:mod:`scripts.rig.start_watch`; then the
        flight computer's own ``rig.start_timeout_s``): the plant waits for the start without
        its own bound, until a stop signal or the end of ``rig up``.
    """

    role = "plant"
    retry_open = False

    def __init__(self, cfg: RigConfig, scenario: Scenario, run_dir: str | Path,
                 duration_s: float | None = None, stop: threading.Event | None = None,
                 resume: str | Path | None = None, supervised: bool = False) -> None:
        super().__init__(cfg, run_dir, "plant", stop)
        self.supervised = supervised
        self.scenario = scenario
        self.duration_s = duration_s
        law = controller_config(cfg, scenario).controller.law
        self.sample_time_s = law.sample_time_s
        self.delay_s = law.computation_delay_s
        self.frames = sensor_frames(law.measurement)
        self.bounds = DivergenceBounds.of(plant_config(cfg, scenario).simulation.divergence)
        self.plant: Plant = build_plant(cfg, scenario)
        self.h = self.period_s = self.plant.step_s
        self.lateness = LatenessStats(self.h)
        self._t0_ns: int | None = None
        self._end_k: int | None = None  # real time: the step ending a run without a stop
        self._pending: tuple[dict, int, float] | None = None
        self._held: dict = self._trim_controls()
        self._last_control_mono: float | None = None
        self._watchdog_tripped = False
        self._flooded = False  # rig.flood.action taken
        self._peer_stopped = False
        self._next_status = 0.0
        self.bus_every = max(1, round(1.0 / (cfg.telemetry.bus_rate_hz * self.h)))
        self.sensor_every = cfg.rig.sensor_every_steps
        self.truth = self.add_log("truth.csv", TRUTH_RECORD_COLUMNS, integer=("k", "overrun"))
        self.rx_log = None
        self.resumed = self._resume(resume) if resume is not None else None

    def _resume(self, truth_csv: str | Path) -> str:
        """Take the last complete row of a previous plant's truth record (state, controls)."""
        columns = read_csv(Path(truth_csv))
        if not len(columns.get("t", ())):
            raise HilrigError(f"--resume {truth_csv}: no complete truth row to resume from")
        last = {name: values[-1] for name, values in columns.items()}
        self.plant.x = np.array([float(last[n]) for n in STATE_NAMES])
        self._held = {"elevator_rad": float(last["elevator_dev"]),
                      "flap_rad": float(last["flap_dev"]), "throttle": float(last["throttle"])}
        apply_controls(self.plant, self._held)
        return (f"resumed from t={float(last['t']):.3f} s of {truth_csv}: V={float(last['V']):.2f} "
                f"theta={float(last['theta']):+.4f}")

    # ------------------------------------------------------------------ helpers
    def _truth_row(self, t: float, k: int, x, lateness_s: float | str = "",
                   overrun: int | str = "", mono_s: float | str = "") -> None:
        u, trim_u = self.plant.u, self.plant.trim_u
        deviation = (float(u[0] - trim_u[0]), float(u[1] - trim_u[1]), float(u[2]))
        self.writer.submit_row(self.truth, [
            *truth_row(t, x.tolist(), deviation), k, lateness_s, overrun, mono_s])

    def status(self) -> dict:
        """The node's figures: state, controls, steps, lateness, watchdog."""
        return {
            "sensors": self.plant.sensors(), "controls": dict(self._held),
            "steps": self.lateness.count, "max_lateness_s": self.lateness.max_s,
            "watchdog": {"periods": self.cfg.rig.watchdog.periods,
                         "action": self.cfg.rig.watchdog.action,
                         "trips": sum(e["kind"] == "watchdog" for e in self.events)},
        }

    def _heartbeat(self, transport: Transport, state: str) -> None:
        uptime = 0 if self._t0_ns is None else (time.monotonic_ns() - self._t0_ns) // NS
        transport.send(self.encoder.encode("heartbeat", {
            "node": NODES["plant"], "state": NODE_STATES[state], "uptime_s": min(uptime, 65535)}))

    def _publish(self, transport: Transport) -> None:
        sensors = self.plant.sensors()
        for frame in self.frames:
            transport.send(self.encoder.encode(frame, sensors))

    def _publish_health(self, transport: Transport) -> None:
        """The low-rate frames for the telemetry bridge: truth (alpha, q) and health."""
        x = self.plant.x
        transport.send(self.encoder.encode("truth", {"alpha_rad": float(x[0]),
                                                     "pitch_rate_rad_s": float(x[3])}))
        self.send_health(transport, "plant")

    # ------------------------------------------------------------------ receive
    def on_frame(self, frame, timestamp: float) -> None:
        """Hold the newest controls; the flight computer's start and stop; answer its clock
        requests."""
        if frame.name == "controls":
            self._pending = (frame.values, frame.counter, timestamp)
        elif frame.name == "clock":
            if frame.values["kind"] == CLOCK_KINDS["request"] and \
                    frame.values["node"] == NODES["flight_computer"]:
                self._answer_clock(frame.values["seq"], timestamp)
        elif frame.name == "sync" and frame.values["node"] == NODES["flight_computer"]:
            kind = frame.values["kind"]
            if kind == SYNC_KINDS["start"] and self._t0_ns is None:
                self._t0_ns = round(timestamp * NS)
            elif kind == SYNC_KINDS["stop"]:
                self._peer_stopped = True

    def _answer_clock(self, seq: int, arrival_s: float) -> None:
        """Answer clock request ``seq`` taken at ``arrival_s`` (``t2``): its low and high
        words, then ``t3``'s low word, stamped just before its frame is sent
        (:mod:`bus.runtime.clock_offset`)."""
        transport, plant = self.transport, NODES["plant"]
        for kind, word in answer_words(arrival_s):
            transport.send(self.encoder.encode("clock", {
                "node": plant, "kind": kind, "seq": seq, "stamp_us": word}))
        transport.send(self.encoder.encode("clock", {
            "node": plant, "kind": CLOCK_KINDS["transmit"], "seq": seq,
            "stamp_us": low_word(time.monotonic())}))

    def on_flood(self, kind: str, name: str) -> None:
        """The first flood or intrusion of a type: ``rig.flood.action`` (once per run)."""
        super().on_flood(kind, name)
        action = self.cfg.rig.flood.action
        if self._flooded or action == "continue":
            return
        self._flooded = True
        self._pending = None
        if action == "trim":
            self._hold_trim()
        self.event("flood_action", f"action {action}: no further controls applied")

    def _trim_controls(self) -> dict:
        return {"elevator_rad": 0.0, "flap_rad": 0.0, "throttle": float(self.plant.trim_u[2])}

    def _hold_trim(self) -> None:
        """The watchdog's and the flood guard's ``trim`` action: trim controls from now on."""
        self._held = self._trim_controls()
        apply_controls(self.plant, self._held)

    # ------------------------------------------------------------------ real time
    def _apply_pending(self, applied_s: float) -> None:
        if self._pending is None or self._flooded:
            return
        values, counter, rx_mono = self._pending
        self._pending = None
        self._held = dict(values)
        apply_controls(self.plant, values)
        self._last_control_mono = rx_mono
        if self._watchdog_tripped:
            self._watchdog_tripped = False
            self.event("watchdog_clear", f"controls resumed (counter {counter})")
        self.writer.submit_batched(self.rx_log.write, [
            self.k * self.h, self.k, counter, rx_mono, applied_s, values["elevator_rad"],
            values["flap_rad"], values["throttle"]])

    def _watchdog(self, now_s: float) -> None:
        assert self._t0_ns is not None
        since = self._last_control_mono if self._last_control_mono is not None \
            else self._t0_ns / NS
        age = now_s - since
        limit = self.cfg.rig.watchdog.periods * self.sample_time_s
        if age <= limit or self._watchdog_tripped or self._flooded:
            return
        self._watchdog_tripped = True
        action = self.cfg.rig.watchdog.action
        self.event("watchdog", f"controls {age * 1e3:.1f} ms old (> {limit * 1e3:.1f} ms); "
                               f"action {action}")
        if action == "trim":
            self._hold_trim()
        elif action == "stop":
            raise RunFinished(Verdict.ABORTED, f"watchdog: controls {age * 1e3:.1f} ms old at "
                                             f"t={self.k * self.h:.3f} s")

    def run_realtime(self, transport: Transport) -> None:
        """Wait for the start, then step on absolute deadlines until stopped (see module):
        the base's loop (:meth:`~bus.runtime.paced_loop.PacedLoop.run_paced`) with this
        node's :meth:`await_start`, :meth:`on_tick` and :meth:`after_tick`.

        Leaving the divergence bounds or the model's domain raises
        :class:`~plant_sim.errors.Diverged` (the verdict ``diverged``).
        """
        check_realtime_step(self.h)
        self.guard_floods(self.sample_time_s)
        self.rx_log = self.add_log("controls_rx.csv", RX_COLUMNS)
        rig = self.cfg.rig
        copy.deepcopy(self.plant).step()  # load the compiled step before the clock starts
        self.freeze_heap()
        self.measure_floor()
        self._end_k = None if self.duration_s is None else round(
            (self.duration_s + rig.stop_grace_s) / self.h)
        self.run_paced(transport, self.h, wait=rig.scheduling.plant_wait,
                       switch_interval_s=GIL_SWITCH_INTERVAL_S)

    def await_start(self, transport: Transport) -> int:
        """The flight computer's start (a resumed plant starts at once); its arrival [ns].
        Meanwhile the initial state and an *init* heartbeat go out every 10 ms."""
        if self.resumed is not None:  # restarted: the flight computer is already sampling
            self._t0_ns = time.monotonic_ns()
            self.event("rejoin", self.resumed)
        timeout = self.cfg.rig.start_timeout_s
        deadline = math.inf if self.supervised else time.monotonic() + timeout
        next_publish = 0.0
        while self._t0_ns is None:
            now = time.monotonic()
            if self.stop.is_set():
                raise RunFinished(Verdict.STOPPED,
                                  f"stopped ({signal_name(self.stop)}) before the start")
            if now > deadline:
                raise RunFinished(Verdict.ABORTED,
                                  f"no start from the flight computer within {timeout} s")
            if now >= next_publish:
                self._publish(transport)
                self._heartbeat(transport, "init")
                next_publish = now + ARMED_PUBLISH_S
            self.drain(transport, min(ARMED_PUBLISH_S, max(0.0, next_publish - now)))
            if now >= self._next_status:
                self.write_status()
                self._next_status = now + self.cfg.rig.status_period_s
        self._heartbeat(transport, "running")
        self.event("start", "flight computer's start received")
        return self._t0_ns

    def on_tick(self, transport: Transport, tick: Tick) -> None:
        """Step ``k``'s start: the newest controls, the watchdog, the sensor and health
        frames when due, the truth row, the bounds."""
        k = tick.k
        self._apply_pending(time.monotonic())
        self._watchdog(time.monotonic())
        if k % self.sensor_every == 0:
            self._publish(transport)
        if k % self.bus_every == 0:
            self._publish_health(transport)
        self._truth_row(k * self.h, k, self.plant.x, tick.late_s, tick.missed, tick.start_s)
        check_bounds(self.plant, self.bounds)
        if k % self.status_every == 0:
            self._heartbeat(transport, "running")

    def after_tick(self, transport: Transport, tick: Tick) -> None:
        """The flight computer's stop, the end of the duration, else integrate the step."""
        if self._peer_stopped:
            self._stop_received(self.k * self.h)
        if self._end_k is not None and self.k >= self._end_k:
            raise RunFinished(Verdict.COMPLETED, "duration reached without the flight "
                                               "computer's stop")
        step(self.plant)

    def _stop_received(self, t: float, detail: str = "") -> None:
        """End the run on the flight computer's stop: ``completed`` at the end of the run,
        ``interrupted`` if the stop came a sample or more before it (the stop's sender gave
        up early, or it is not this run's flight computer).  A resumed plant (restarted mid-run)
        cannot know how long it was down: the flight computer's stop is the run's end."""
        T = self.sample_time_s
        end = None if self.duration_s is None else round(self.duration_s / T) * T
        if end is not None and self.resumed is None and t < end - T + 1e-9:
            raise RunFinished(Verdict.INTERRUPTED, f"flight computer's stop{detail} received at "
                                                   f"t={t:.3f} s, before the end (t={end:.3f} s)")
        raise RunFinished(Verdict.COMPLETED, f"flight computer's stop{detail} received")

    # ------------------------------------------------------------------ lockstep
    def run_lockstep(self, transport: Transport) -> None:
        """Serve lockstep requests: ``run_sample(command, T, tau)`` per step."""
        self.enter_lockstep(self.sample_time_s)
        ls = self.cfg.bus.lockstep
        server = LockstepServer(transport, self.catalog, self.frames, ls.peer_timeout_s,
                                math.inf if self.supervised else None)
        self.decoder = server.decoder
        period, delay = self.sample_time_s, self.delay_s
        # load the compiled step before the first request (as real time does before its
        # clock starts): the first call costs ~10 ms, which step 0 would otherwise wait
        copy.deepcopy(self.plant).run_sample(dict(self._held), period, delay)
        # status and record flushes on the wall clock (see the flight computer's lockstep)
        status_period = self.cfg.rig.status_period_s
        monotonic = time.monotonic
        next_status = [monotonic()]

        # the truth row of step k: x_k and the command of sample k (taken before run_sample,
        # written once the answer is sent, while the flight computer computes)
        row: list = [None, None]

        def on_controls(k: int, controls: dict) -> dict:
            self.k = k
            self._held = controls
            row[0], row[1] = k, self.plant.x.copy()
            try:
                run_sample(self.plant, controls, period, delay, self.bounds)
            except Diverged as exc:
                if not exc.domain:
                    after_answer(k)  # the row of the sample that ended outside the bounds
                raise
            return self.plant.sensors()

        def after_answer(k: int) -> None:
            if row[0] != k:
                return
            self._truth_row(k * period, k, row[1])
            row[0] = None
            now = monotonic()
            if now >= next_status[0]:
                next_status[0] = now + status_period
                self.write_status()

        server.serve(on_controls, self.plant.sensors(), stop=self.stop,
                     after_answer=after_answer)
        self.k = server.steps
        self._truth_row(server.steps * period, server.steps, self.plant.x)
        if self.stop.is_set():
            raise self.stopped(at=False)
        self._stop_received(server.steps * period, f" after {server.steps} steps")

    # ------------------------------------------------------------------ entry
    def main(self, transport: Transport, lockstep: bool) -> None:
        """Lockstep or real time (a :class:`~plant_sim.errors.Diverged` is the verdict
        ``diverged``: :func:`~bus.runtime.run_end.node_outcome`)."""
        self.schedule(self.cfg.rig.scheduling.plant_cpus, lockstep)
        if lockstep:
            self.run_lockstep(transport)
        else:
            self.run_realtime(transport)
