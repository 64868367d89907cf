"""One base for the rig's node processes: records, status, signals, pacing and the run end.

A node is :class:`NodeBase` plus its own behaviour: :meth:`NodeBase.on_frame` for each
accepted frame; in real time the hooks of the base's deadline loop
(:class:`bus.runtime.paced_loop.PacedLoop`: the start handshake, each tick's work, after it);
its :meth:`NodeBase.main` (lockstep, or the loop); and :meth:`NodeBase.status` for its
figures.  The base owns the event log (``<prefix>_events.csv``), the status file
(``<prefix>_status.json``, rewritten every ``rig.status_period_s``), the bus recording
(``bus_<prefix>.log``), the background record writer, the decoder, and the run's end: a
:class:`~bus.runtime.run_end.RunFinished` (or a bus or config error, or a stop signal) becomes
the final verdict and reason, every record is closed and the final status written.  Its clock and
statistics are :mod:`bus.runtime.clock`'s and :mod:`bus.runtime.stats`'s; :func:`node_main`
is every node's ``python -m`` entry.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from bus.backends import open_transport
from bus.catalog import NODES
from bus.codec import DecodedFrame, FrameDecoder, FrameEncoder
from bus.errors import BusError
from bus.fault_injection import injection_from_env
from bus.flood import FloodGuard, frame_rates
from bus.recording import BusRecorder
from bus.runtime.arguments import add_node_arguments, load_node_arguments
from bus.runtime.clock import sleeping
from bus.runtime.clock_identity import clock_identity
from bus.runtime.host_floor import HOST_CAUSES, StallWatch, floor_text, measure_floor, stall_text
from bus.runtime.os_scheduling import apply_scheduling, freeze_heap, lockstep_scheduling
from bus.runtime.paced_loop import PacedLoop
from bus.runtime.records import BackgroundWriter, CsvLog, write_flushed
from bus.runtime.run_end import RunFinished, node_outcome
from bus.runtime.signals import signal_name, stop_on_signals, watch_parent
from bus.runtime.stats import LatenessStats
from bus.status_file import write_json_atomic
from bus.transport import Transport, sent_frames
from config.bus_schema import BusConfig
from config.errors import HilrigError
from config.full_config import RigConfig
from config.verdicts import EXIT_REFUSED, Verdict, exit_code

EVENT_COLUMNS = ("t", "mono_s", "kind", "detail")
STALL_EVENTS = 20
"""Stalls recorded as events before only the longest-so-far are (:meth:`NodeBase.iteration`)."""


class NodeBase(PacedLoop):
    """Common state and loop of a node process.

    Parameters
    ----------
    cfg : RigConfig
    run_dir : path
    prefix : str
        Names the node's files (``<prefix>_status.json``, ``<prefix>_events.csv``,
        ``bus_<prefix>.log``).
    stop : threading.Event, optional
        Set (by SIGTERM/SIGINT/SIGHUP, :func:`bus.runtime.signals.stop_on_signals`, or the
        parent's exit, :func:`~bus.runtime.signals.watch_parent`) to end the run.
    bus : BusConfig, optional
        The bus settings the codec uses (default ``cfg.bus``; the flight computer's are its
        scenario's view of the config).
    """

    role = "node"
    """Transport role (:data:`bus.transport.ROLES`) and the report's ``role``."""
    transport_role: str | None = None
    """The transport role when it is not :attr:`role` (the dashboard opens the bus as the
    ground station's bridge does)."""
    retry_open = True
    """Retry opening the transport for ``rig.start_timeout_s`` (:meth:`open`)."""

    def __init__(self, cfg: RigConfig, run_dir: str | Path, prefix: str,
                 stop: threading.Event | None = None, bus: BusConfig | None = None) -> None:
        from bus.catalog import Catalog

        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix
        self.stop = stop or threading.Event()
        self.catalog = Catalog.from_config(cfg.bus if bus is None else bus)
        self.encoder = FrameEncoder(self.catalog)
        self.decoder = FrameDecoder(self.catalog)
        self.events: list[dict] = []
        self.verdict, self.reason = Verdict.COMPLETED.value, ""
        self.mode, self.k, self.period_s = "realtime", 0, 0.0
        self.lateness: LatenessStats | None = None
        self.scheduling: dict | None = None
        self.floor: dict | None = None
        self.stall_watch: StallWatch | None = None
        self.transport: Transport | None = None
        self.flood: FloodGuard | None = None
        self.writer = BackgroundWriter()
        self.clock_identity = clock_identity()
        period = cfg.bus.recording.flush_period_s
        self._logs: list[CsvLog] = []
        self.event_log = self.add_log(f"{prefix}_events.csv", EVENT_COLUMNS,
                                      text=("kind", "detail"))
        self.recorder = (BusRecorder(self.run_dir / f"bus_{prefix}.{cfg.bus.recording.format}",
                                     flush_period=period) if cfg.bus.recording.enabled else None)

    # ------------------------------------------------------------------ records
    def add_log(self, name: str, columns, text=(), integer=()) -> CsvLog:
        """A CSV record in the run directory, flushed with the status and closed at the end
        (``text``, ``integer``: its text and whole-number columns,
        :class:`~bus.runtime.records.CsvLog`)."""
        log = CsvLog(self.run_dir / name, columns, self.cfg.bus.recording.flush_period_s,
                     text=text, integer=integer)
        self._logs.append(log)
        return log

    def record(self, log: CsvLog, row) -> None:
        """Write a row off the loop, flushed at once (events, set points: rare and precious)."""
        self.writer.submit(write_flushed, log, row)

    def event(self, kind: str, detail: str) -> None:
        """Log an event (kept in the status's last 50)."""
        row = {"t": self.time_s(), "mono_s": time.monotonic(), "kind": kind, "detail": detail}
        self.events.append(row)
        self.record(self.event_log, row)

    def time_s(self) -> float:
        """The node's time for records [s]: ``k`` periods."""
        return self.k * self.period_s

    # ------------------------------------------------------------------ status
    def status(self) -> dict:
        """The node's own figures (merged into :meth:`report`)."""
        return {}

    def report(self, final: bool = False) -> dict:
        """The status file's content: base fields plus :meth:`status`."""
        timing = self.lateness
        return {
            "role": self.role, "final": final, "mode": self.mode, "pid": os.getpid(),
            "t": self.time_s(), "k": self.k,
            "verdict": self.verdict if final else "running", "reason": self.reason,
            "overruns": timing.overruns if timing else 0,
            "timing": timing.summary() if final and timing and self.mode == "realtime" else None,
            "frames": self.decoder.stats, "sent": sent_frames(self.transport),
            "frame_reasons": list(self.decoder.reasons)[-10:],
            "scheduling": self.scheduling, "host_floor": self.floor,
            "stalls": self.stall_watch.summary() if self.stall_watch else None,
            "flood": self.flood.summary() if self.flood is not None else None,
            "writer_longest_s": self.writer.longest_s, "clock_identity": self.clock_identity,
            "events": self.events[-50:], **self.status(),
        }

    def write_status(self, final: bool = False) -> None:
        """Queue the status file and a flush of every record."""
        self.writer.submit(write_json_atomic, self.run_dir / f"{self.prefix}_status.json",
                           self.report(final))
        for log in self._logs:
            self.writer.submit(log.flush)

    # ------------------------------------------------------------------ loop
    def on_frame(self, frame: DecodedFrame, timestamp: float) -> None:
        """Handle one accepted frame (default: ignore it)."""

    def on_flood(self, kind: str, name: str) -> None:
        """The first ``flood`` or ``intrusion`` of frame type ``name`` (:mod:`bus.flood`):
        an event (default; a node adds its own action)."""
        counts = self.flood.counts[name]
        self.event(kind, f"{name}: {counts[kind]} frame(s) "
                         + ("beyond its schedule's budget "
                            f"({self.flood.budget_hz.get(name)}/s)"
                            if kind == "flood" else "of a type no other node sends"))

    def _flood_seen(self, kind: str, name: str) -> None:
        if self.flood.counts[name][kind] == 1:
            self.on_flood(kind, name)

    def guard_floods(self, sample_time_s: float) -> None:
        """Budget every received frame type by the senders' schedule from now on
        (:class:`bus.flood.FloodGuard`; ``sample_time_s``: the flight computer's T)."""
        ids = {f.frame_id: f.name for f in self.catalog.frames.values()}
        self.flood = FloodGuard(ids, frame_rates(self.cfg, sample_time_s),
                                self.transport_role or self.role, self.period_s)

    def drain(self, transport: Transport, timeout: float = 0.0) -> None:
        """Decode the frames waiting (the first within ``timeout``) into :meth:`on_frame`.

        With :meth:`guard_floods`, an intrusion is counted and dropped undecoded, a frame
        beyond its type's budget is counted and not handed on, and one call takes at most
        ``per_call`` frames (the rest stay queued).
        """
        received = transport.recv(timeout)
        flood = self.flood
        taken = 0
        while received is not None:
            frame_id, stamp = received.arbitration_id, received.timestamp
            if flood is not None and flood.intrusion(frame_id):
                self._flood_seen("intrusion", flood.name(frame_id))
            else:
                frame = self.decoder.decode(frame_id, received.data, stamp)
                accepted = isinstance(frame, DecodedFrame)
                if flood is not None and not flood.admit(frame_id, stamp, accepted):
                    self._flood_seen("flood", flood.name(frame_id))
                elif accepted:
                    self.on_frame(frame, stamp)
            taken += 1
            if flood is not None and taken >= flood.per_call:
                return
            received = transport.recv(0.0)

    def idle(self, transport: Transport, wait: str) -> Callable[[float], object]:
        """The ``idle`` of this node's :class:`~bus.runtime.clock.DeadlineClock` waits.

        ``wait`` (``rig.scheduling.<node>_wait``): ``"event"`` blocks in the transport's
        receive (:meth:`drain` with the time left), so the loop wakes on each frame or at
        the timeout; ``"sleep"`` drains and sleeps the whole wait
        (:func:`~bus.runtime.clock.sleeping`).  Neither polls: a loop at ``SCHED_FIFO``
        that woke every fraction of a period multiplied its wake-ups (README, real time).
        """
        if wait == "event":
            return lambda timeout: self.drain(transport, timeout)
        return sleeping(lambda: self.drain(transport))

    def measure_floor(self) -> None:
        """Real time, before the clock starts: the host's floor on this thread's CPU with its
        policy (:func:`bus.runtime.host_floor.measure_floor`, ``rig.scheduling.floor_s`` at
        the plant step), in :attr:`floor` and an event."""
        sched = self.cfg.rig.scheduling
        if sched.floor_s <= 0:
            return
        self.floor = measure_floor(self.cfg.simulation.plant_step_s, sched.spin_s,
                                   sched.floor_s)
        self.event("host_floor", floor_text(self.floor))

    def watch_stalls(self, period_s: float) -> StallWatch:
        """Start naming this thread's stalls (:class:`bus.runtime.host_floor.StallWatch`);
        call :meth:`iteration` at each start of the loop."""
        self.stall_watch = StallWatch(period_s, self.cfg.rig.scheduling.stall_s)
        return self.stall_watch

    def iteration(self, start_ns: int) -> bool:
        """One start of the watched loop (``time.monotonic_ns``): a stall becomes an event,
        the first :data:`STALL_EVENTS` and then each longer than all before it (an
        overloaded host stalls a loop hundreds of times a second: all are counted).
        Returns whether a stall that was the host's alone came before this start (for
        :meth:`LatenessStats.add`'s ``host_stall``)."""
        stall = self.stall_watch.sample(start_ns)
        if stall is None:
            return False
        if self.stall_watch.count <= STALL_EVENTS or stall["longest"]:
            self.event("stall", stall_text(stall, self.stall_watch.throttle))
        return stall["cause"] in HOST_CAUSES

    def stopped(self, at: bool = True) -> RunFinished:
        """The ending of a stop signal (``at``: with the node's time)."""
        where = f" at t={self.time_s():.3f} s" if at else ""
        return RunFinished(Verdict.STOPPED, f"stopped by {signal_name(self.stop)}{where}")

    def schedule(self, cpus, lockstep: bool) -> None:
        """Ask for the node's OS scheduling on ``cpus`` (lockstep: affinity only, the whole
        process; real time: ``rig.scheduling.fifo``/``priority`` for this thread, every
        other thread off the plant's CPUs, and ``rig.scheduling.cpu_latency_qos``)."""
        sched = self.cfg.rig.scheduling
        self.scheduling = (lockstep_scheduling(cpus) if lockstep
                           else apply_scheduling(sched.fifo, sched.priority, cpus,
                                                 keep_off=sched.plant_cpus,
                                                 latency_qos=sched.cpu_latency_qos))

    def freeze_heap(self) -> None:
        """Real time, before the clock starts: freeze the start-up heap
        (:func:`bus.runtime.os_scheduling.freeze_heap`), reported as
        ``scheduling.frozen_objects``."""
        self.scheduling = {**(self.scheduling or {}), "frozen_objects": freeze_heap()}

    def enter_lockstep(self, period_s: float) -> None:
        """Switch to lockstep: ``mode``, time in samples of ``period_s``, and records written
        in the caller's thread (no deadline to protect; no GIL hand-over on every frame)."""
        self.mode, self.period_s = "lockstep", period_s
        self.writer.close()
        self.writer = BackgroundWriter(threaded=False)

    def send_health(self, transport: Transport, node: str, saturated: bool = False) -> None:
        """The ``status`` frame for the telemetry bridge: saturation, frames lost and
        corrupt, overruns."""
        stats = self.decoder.stats.values()
        transport.send(self.encoder.encode("status", {
            "node": NODES[node], "saturated": int(saturated),
            "frames_lost": min(4095, sum(s["lost"] for s in stats)),
            "frames_corrupt": min(4095, sum(s["corrupt"] + s["unknown"] + s["wrong_length"]
                                            for s in stats)),
            "overruns": min(65535, self.lateness.overruns if self.lateness else 0)}))

    def main(self, transport: Transport, lockstep: bool) -> None:
        """The node's run; must end by raising :class:`RunFinished`."""
        raise NotImplementedError

    def open(self) -> Transport:
        """The node's transport, retried for ``rig.start_timeout_s`` (a Zenoh client cannot
        open before the plant listens), with the faults of ``rig soak --fault-site sender``
        in its sends if the environment asks (:func:`bus.fault_injection.injection_from_env`)."""
        deadline = time.monotonic() + self.cfg.rig.start_timeout_s
        while True:
            try:
                transport = open_transport(self.cfg.bus, self.transport_role or self.role,
                                           recorder=self.recorder)
            except BusError:
                if not self.retry_open or time.monotonic() > deadline or self.stop.is_set():
                    raise
                time.sleep(0.5)
                continue
            try:
                return injection_from_env(transport, self.transport_role or self.role)
            except BaseException:
                transport.close()
                raise

    def run(self, lockstep: bool = False) -> dict:
        """Open the transport, :meth:`main`, close every record; return the final report
        (the verdict of whatever ended the run: :func:`~bus.runtime.run_end.node_outcome`)."""
        try:
            with self.open() as transport:
                self.transport = transport
                self.write_status()  # "ready": the transport is open
                self.main(transport, lockstep)
        except Exception as exc:  # noqa: BLE001 - every ending gets a verdict and an event
            self.verdict, self.reason = node_outcome(exc)
        finally:
            self.event("end", f"{self.verdict}: {self.reason}")
            self.close()
        return self.report(final=True)

    def close(self) -> None:
        """Finish queued writes, close every record, write the final status."""
        self.writer.close()
        for log in self._logs:
            log.close()
        if self.stall_watch is not None:
            self.stall_watch.close()
        if self.recorder is not None:
            self.recorder.close()
        write_json_atomic(self.run_dir / f"{self.prefix}_status.json", self.report(final=True))


def node_main(prog: str, description: str, make_node: Callable, argv: list[str] | None,
              add_arguments: Callable | None = None) -> int:
    """The shared ``main`` of ``python -m plant_sim`` and ``python -m flight_computer``.

    Parses the node arguments (:func:`bus.runtime.arguments.add_node_arguments` plus
    ``add_arguments(parser)``), builds the node with ``make_node(args, cfg, scenario,
    duration_s, stop)``, runs it, prints its final report as one JSON line and returns its
    verdict's exit code (:class:`config.verdicts.Verdict`; 2 for a refused configuration).
    """
    parser = argparse.ArgumentParser(prog=f"python -m {prog}", description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_node_arguments(parser)
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    stop = stop_on_signals()
    watch_parent(stop)
    try:
        cfg, scenario, duration = load_node_arguments(args)
        node = make_node(args, cfg, scenario, duration, stop)
    except HilrigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    report = node.run(lockstep=args.lockstep)
    print(json.dumps({k: report[k] for k in ("role", "verdict", "reason", "t", "k")}))
    return exit_code(report["verdict"])
