"""``rig up``'s engine: start the CAN hub and both node processes, watch them, judge the run.

:func:`run_rig` designs the controller first (the flight-computer process never designs: it
does not import the plant model) and writes the run directory:
``config.json``, ``design.json`` (the stored design the flight computer runs, as
``rig design --save`` writes it), the nodes' ``truth.csv``, ``controls_rx.csv``,
``fc.csv``, event CSVs, bus logs and status files, the processes' stderr, and
``summary.json``.  Every figure of the summary is computed from those
records (:func:`scripts.rig.run_judge.summarize_run`).  The runner keeps its own event log,
``rig_events.csv`` (parts started with their PIDs and ended, signals, failures, the verdict),
and watches the CAN hub it started: if the hub ends, it stops the nodes and names the hub.
The child processes are handled by :mod:`scripts.rig.node_processes`; the closing table is
:mod:`scripts.rig.closing_table`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from bus.can_hub import CanHub
from bus.errors import BusError
from bus.ports import PortClaim
from bus.runtime.host_floor import fifo_or_not, floor_with
from bus.runtime.os_scheduling import leave_realtime_cpus, pin_threads
from bus.runtime.signals import StopSignals
from config import load_config
from config.full_config import RigConfig
from config.rig_schema import check_realtime_step
from config.scenario_catalog import Scenario, controller_config, load_scenario
from config.verdicts import exit_code
from flight_computer.design_store import save_design
from flight_computer.lqr_design import design_controller
from scripts.rig.dashboard_process import DashboardProcess
from scripts.rig.node_processes import (
    STATUS_FILES,
    Child,
    exit_text,
    node_command,
    read_json,
    spawn,
    status_line,
    stop_all,
    terminate,
    wait_for_file,
)
from scripts.rig.rig_options import UpOptions
from scripts.rig.run_ending import one_line
from scripts.rig.run_isolation import isolate_run
from scripts.rig.run_judge import summarize_run, telemetry_summary
from scripts.rig.runner_log import RunnerLog
from scripts.rig.start_watch import StartWatch
from scripts.rig.stop_policy import PEER_ENDED, SIGNAL, TIMEOUT, StopPolicy
from scripts.run_directory import (
    RecordsError,
    disk_problem,
    new_run_dir,
    write_config,
    write_json,
)

DESIGN_FILE = "design.json"
"""The stored controller design of a run (the flight computer's ``--design``)."""


@dataclass
class PreparedRun:
    """A run directory ready for the nodes (:func:`prepare_run`)."""

    cfg: RigConfig
    scenario: Scenario
    overrides: list[str]
    """The ``--set`` strings the nodes get (``--transport`` included)."""
    run_dir: Path
    duration_s: float
    mode: str
    design_path: Path
    claim: PortClaim | None = None
    """The run's port claim (:mod:`bus.ports`), to release when the run is over."""
    fifo_choice: dict | None = None
    """:func:`choose_fifo`'s figures and decision (``None``: not measured)."""


def prepare_run(opts: UpOptions, nodes_here: bool = True, listens: bool = True) -> PreparedRun:
    """Load the config (with the run's id and ports,
    :func:`scripts.rig.run_isolation.isolate_run`), make the run
    directory, write ``config.json`` and ``design.json``; the run's ports are claimed until
    ``claim.release()``.  ``nodes_here``: the nodes run in this process's place (its CPUs,
    its privileges), so its floor decides :func:`choose_fifo`; nodes in containers or on
    hosts of their own keep ``rig.scheduling.fifo`` and measure their own floor.
    ``listens``: this host listens on the run's ports (not a flight computer's own host)."""
    overrides = list(opts.overrides)
    if opts.transport:
        overrides.append(f"bus.transport={opts.transport}")
    cfg, overrides, claim = isolate_run(opts.config_dir, overrides, listens)
    try:
        if not opts.lockstep:  # before the floor, whose bare loop runs at the plant's step
            check_realtime_step(cfg.simulation.plant_step_s)
        fifo_choice = None if opts.lockstep or not nodes_here else choose_fifo(cfg)
        if fifo_choice is not None and not fifo_choice["keep_fifo"]:
            overrides.append("rig.scheduling.fifo=false")
            cfg = load_config(opts.config_dir, overrides)
        scenario = load_scenario(opts.scenario, opts.config_dir)
        duration = opts.duration_s if opts.duration_s is not None else cfg.rig.duration_s
        mode = "lockstep" if opts.lockstep else "realtime"
        name = f"{scenario.name}-{cfg.bus.transport}{'-lockstep' if opts.lockstep else ''}"
        run_dir = new_run_dir(name, cfg.rig.runs_dir, opts.run_dir).resolve()  # nodes: ROOT
        claim.update(run_dir=str(run_dir))
        write_config(run_dir, cfg, {"run": {"scenario": scenario.name, "overrides": overrides,
                                            "mode": mode, "duration_s": duration}})
        design_path = run_dir / DESIGN_FILE
        ctrl_cfg = controller_config(cfg, scenario)
        save_design(design_path, ctrl_cfg, design_controller(ctrl_cfg), scenario.name)
    except BaseException:
        claim.release()
        raise
    return PreparedRun(cfg, scenario, overrides, run_dir, duration, mode, design_path, claim,
                       fifo_choice)


def choose_fifo(cfg: RigConfig) -> dict | None:
    """Real time with ``rig.scheduling.fifo`` and ``fifo_fallback``: the host's floor on the
    plant's CPUs at ``SCHED_FIFO`` and at normal scheduling, ``floor_s`` each
    (:func:`bus.runtime.host_floor.floor_with`); ``keep_fifo`` is ``False`` when FIFO is the
    worse (:func:`bus.runtime.host_floor.fifo_or_not`) and the nodes then run without it.
    ``None`` when not asked."""
    sched = cfg.rig.scheduling
    if not (sched.fifo and sched.fifo_fallback and sched.floor_s > 0):
        return None
    args = (sched.priority, list(sched.plant_cpus), cfg.simulation.plant_step_s,
            sched.spin_s, sched.floor_s)
    fifo, other = floor_with(True, *args), floor_with(False, *args)
    keep, reason = fifo_or_not(fifo, other)
    return {"keep_fifo": keep, "reason": reason, "fifo_floor": fifo, "other_floor": other}


def run_time_limit(cfg: RigConfig, duration: float, lockstep: bool) -> float:
    """Wall seconds after which a run that has not ended is stopped (``timeout``)."""
    return cfg.rig.start_timeout_s * 2 + duration * (3.0 if lockstep else 1.0) + 60.0


def run_rig(opts: UpOptions, stream=None) -> dict:
    """Run both nodes (and the CAN hub if needed) and return the summary.

    Parameters
    ----------
    opts : UpOptions
    stream : file, optional
        Where the status line goes (default ``sys.stderr``).

    Returns
    -------
    dict
        The content of ``summary.json`` (also written to the run directory).
    """
    stream = stream or sys.stderr
    with StopSignals() as stops:  # held until the summary is written: a 2nd signal waits too
        run = prepare_run(opts)
        for line in run.claim.taken_over:
            print(f"rig up: {line}", file=stream, flush=True)
        dashboard = None
        try:
            if opts.dashboard:
                try:
                    dashboard = DashboardProcess(opts, run.overrides, run.run_dir,
                                                 run.duration_s, run.cfg)
                except BaseException:
                    run.claim.release()  # _run_prepared releases it otherwise
                    raise
                print(f"rig up: dashboard on {dashboard.url}", file=stream, flush=True)
            summary = _run_prepared(run, opts, stream, stops.received, dashboard)
        finally:
            if dashboard is not None:
                dashboard.stop()
        return summary


def _run_prepared(run: PreparedRun, opts: UpOptions, stream, interrupted: list[str],
                  dashboard: DashboardProcess | None = None) -> dict:
    """:func:`run_rig` once the run is prepared; ``interrupted``: the signals received;
    ``dashboard``: the run's dashboard, already started (``rig up --dashboard``)."""
    cfg, scenario, overrides, run_dir = run.cfg, run.scenario, run.overrides, run.run_dir
    duration, mode, design_path = run.duration_s, run.mode, run.design_path
    claim = run.claim
    hub = None
    bridge: Child | None = None
    children: dict[str, Child] = {}
    log = RunnerLog(run_dir)
    if run.fifo_choice is not None:
        log.event("fifo_kept" if run.fifo_choice["keep_fifo"] else "fifo_fallback",
                  run.fifo_choice["reason"])
    for line in claim.taken_over:
        log.event("port_claim_taken_over", line)
    if dashboard is not None:
        log.event("dashboard_started", f"pid {dashboard.child.process.pid}, {dashboard.url}")
    started = time.monotonic()
    affinity: set[int] | None = None
    try:
        bus = cfg.bus
        needs_hub = bus.transport == "can" and bus.can.interface == "remote" \
            and bus.can.start_hub
        if needs_hub:
            hub = _start_hub(CanHub.from_config(bus.can), log)
        if hub is not None or not needs_hub:
            if opts.supervisor is not None:
                opts.supervisor.start(run_dir, cfg)
            start = StartWatch(run_dir, cfg.rig.node_start_timeout_s)
            _start_nodes(children, opts, overrides, run_dir, duration, design_path, cfg, log,
                         interrupted, start)
            if opts.telemetry and "flight_computer" in children:
                # it outlives the nodes' start and end; the runner stops it after them
                longest = duration + 2 * cfg.rig.start_timeout_s + cfg.rig.stop_grace_s
                bridge = spawn("telemetry", node_command("telemetry", opts, overrides,
                                                          run_dir, longest), run_dir)
                log.event("telemetry_started", f"pid {bridge.process.pid}")
            affinity = _leave_plant_cpus(cfg, opts.lockstep, [
                part.pid for part in (hub, bridge and bridge.process) if part is not None]
                + (dashboard.pids() if dashboard is not None else []))
            _watch(children, cfg, duration, opts, run_dir, stream, interrupted, hub, log,
                   start)
    finally:
        for child in [*children.values(), *([bridge] if bridge else [])]:
            terminate(child)
            child.stderr_file.close()
            log.event(f"{child.role}_ended", exit_text(child.exit_info()))
        if opts.supervisor is not None:
            opts.supervisor.stop()
        if hub is not None:
            hub.stop()
        claim.release()
        if affinity is not None:
            os.sched_setaffinity(0, affinity)
    exits = {role: child.exit_info() for role, child in children.items()}
    broken = any(info.get("returncode") not in (0, None) for info in exits.values())
    problem = disk_problem(run_dir) if broken or log.write_error else None
    if problem and not any(f["part"] == "records" for f in log.failures):
        log.fail("records", problem)
    summary = summarize_run(run_dir, cfg, scenario, mode, exits, interrupted,
                            wall_s=time.monotonic() - started, duration_s=duration,
                            failures=log.failures)
    log.event("verdict", f"{summary['verdict']}: {summary['reason']}")
    log.close()
    summary["events"]["rig"] = log.events
    summary["fifo_choice"] = run.fifo_choice
    if bridge is not None:
        summary["telemetry"] = {"process": bridge.exit_info(),
                                **telemetry_summary(read_json(run_dir / "telemetry_status.json"))}
    if dashboard is not None:
        summary["dashboard"] = dashboard.report()
    save_summary(run_dir, summary, "rig up", stream)
    return summary


def save_summary(run_dir: Path, summary: dict, who: str, stream) -> None:
    """Write ``summary.json``; if the disk refuses it, say so in one line on ``stream``, mark
    the run ``failed`` (naming the cause) and leave the summary to be printed."""
    try:
        write_json(run_dir / "summary.json", summary)
    except RecordsError as exc:
        print(f"{who}: {exc}; summary.json not written (printed instead)", file=stream,
              flush=True)
        if exit_code(summary.get("verdict", "")) == 0:
            summary.update(verdict="failed", reason=f"records: {exc}")
        summary["summary_written"] = False


def _leave_plant_cpus(cfg: RigConfig, lockstep: bool, pids: list) -> set[int] | None:
    """Real time, once the parts started: the runner's thread and every thread of the
    processes ``pids`` (the CAN hub, the telemetry bridge) off the plant's CPUs
    (:func:`bus.runtime.os_scheduling.leave_realtime_cpus`; the nodes move their own
    threads); the runner's affinity to restore after the run, or ``None`` if unchanged."""
    if lockstep or not hasattr(os, "sched_getaffinity"):
        return None
    before = os.sched_getaffinity(0)
    cpus = leave_realtime_cpus(cfg.rig.scheduling.plant_cpus)
    if cpus is None:
        return None
    for pid in pids:
        if pid is not None:
            pin_threads(cpus, pid)
    return before


def _start_hub(hub: CanHub, log: RunnerLog) -> CanHub | None:
    """Start the CAN hub; ``None`` (and a failure in ``log``) if it cannot."""
    try:
        hub.start()
    except BusError as exc:
        log.fail("hub", f"did not start: {one_line(str(exc))}")
        return None
    log.event("hub_started", f"pid {hub.pid}, {hub.url}")
    return hub


def _start_nodes(children: dict, opts: UpOptions, overrides: list[str], run_dir: Path,
                 duration: float, design_path: Path, cfg: RigConfig, log: RunnerLog,
                 interrupted: list[str], start: StartWatch | None = None) -> None:
    """The plant, then (once its transport is open, and unless ``rig up`` was interrupted
    meanwhile) the flight computer; with ``start``, the plant leaves the start's bounds to it
    (``--supervised``, in real time and in lockstep)."""
    command = node_command("plant", opts, overrides, run_dir, duration)
    plant = children["plant"] = spawn(
        "plant", command + ["--supervised"] if start is not None else command, run_dir,
        opts.node_env)
    log.event("plant_started", f"pid {plant.process.pid}")
    wait_for_file(run_dir / STATUS_FILES["plant"], plant, cfg.rig.start_timeout_s)
    if (read_json(run_dir / STATUS_FILES["plant"]) or {}).get("final"):
        try:  # the plant ended already (its transport did not open): let it exit
            plant.process.wait(timeout=cfg.rig.stop_grace_s + 3.0)
        except subprocess.TimeoutExpired:
            pass
    if plant.process.poll() is not None or interrupted:
        return  # the plant could not start (nothing for a flight computer to join), or Ctrl-C
    fc = children["flight_computer"] = spawn(
        "flight_computer",
        node_command("flight_computer", opts, overrides, run_dir, duration, design_path),
        run_dir, opts.node_env)
    if start is not None:
        start.flight_computer_spawned()
    log.event("flight_computer_started", f"pid {fc.process.pid}")


def _watch(children: dict[str, Child], cfg: RigConfig, duration: float, opts: UpOptions,
           run_dir: Path, stream, interrupted: list[str], hub: CanHub | None,
           log: RunnerLog, start: StartWatch | None = None) -> None:
    """Poll the children until both ended, stopping them as :class:`StopPolicy` says (a
    Ctrl-C/SIGTERM forwarded, a lone survivor after its grace, the time limit); stop both if
    the start passes one of ``start``'s bounds (:mod:`scripts.rig.start_watch`).

    The CAN hub the runner started is watched too: if it ends, the run is lost (both nodes
    talk only through it), so the nodes are stopped and the hub is named as the failure.
    """
    rig = cfg.rig
    policy = StopPolicy(run_time_limit(cfg, duration, opts.lockstep), rig.stop_grace_s + 3.0)
    next_status = 0.0
    tty = hasattr(stream, "isatty") and stream.isatty()
    acted: set[str] = set()
    held: set = set()
    hub_lost = False
    while True:
        if opts.supervisor is not None:
            held = opts.supervisor.tick(children, spawn)
        alive = [c for c in children.values() if c.process.poll() is None]
        if hub is not None and not hub_lost and hub.poll() is not None:
            # checked before the nodes' end: they may notice the loss and exit first
            hub_lost = True
            log.fail("hub", f"process (pid {hub.pid}, {hub.url}) {exit_text(hub.exit_info())}"
                            f" at t={log.t():.3f} s")
            stop_all(alive)
        if not alive:
            break
        problem = None if log.failures else disk_problem(run_dir)
        if problem:  # the records are being lost: stop the nodes while they can still say so
            log.fail("records", problem)
            stop_all(alive)
        late_start = start.problem(children) if start is not None and not log.failures else None
        if late_start:
            log.fail(*late_start)
            stop_all(alive)
        running = len(alive) + len(held - {c.role for c in alive})
        for reason in policy.reasons(len(children) - running, len(children), interrupted):
            if reason in acted:
                continue
            acted.add(reason)
            if reason == SIGNAL:
                log.event("signal", f"rig up got {interrupted[0]}; stopping the nodes")
                stop_all(alive)
            elif reason in (TIMEOUT, PEER_ENDED):
                for child in alive:
                    terminate(child)
                if reason == TIMEOUT:
                    log.fail("runner", f"timeout: the nodes did not end within "
                                       f"{policy.limit_s:.0f} s")
        if opts.status and time.monotonic() >= next_status:
            line = status_line(run_dir)
            stream.write(("\r" + line + "   ") if tty else line + "\n")
            stream.flush()
            next_status = time.monotonic() + rig.status_period_s
        time.sleep(0.05)
    if opts.status and tty:
        stream.write("\n")
