"""The rig with its nodes started elsewhere (``docker compose up rig``): supervisor and node side.

``rig up --external-nodes`` (the compose service ``rig``) is :func:`scripts.rig.rig_runner.run_rig`
without the processes: it prepares the run (:func:`~scripts.rig.rig_runner.prepare_run`:
``config.json``, ``design.json``; it does not choose the nodes' scheduling for them: its own
container has neither their CPUs nor their privileges), starts the CAN hub when the config
asks for it, then
announces the run in the shared runs directory (:data:`ANNOUNCE`, written last, atomically),
waits for both nodes and judges the run with :func:`~scripts.rig.run_judge.summarize_run`
(``summary.json``; the closing table and the exit code are ``rig up``'s).

``rig up --node ROLE`` (the services ``plant`` and ``flight-computer``) waits for an
announcement made after this process started, starts that node with
:func:`~scripts.rig.node_processes.node_command` (the run's scenario, duration, mode and ``--set``
overrides; the flight computer with the run's ``design.json``), passes SIGTERM/SIGINT/SIGHUP,
the supervisor's stop request (:data:`STOP_FILE`) and the supervisor's death (its heartbeat,
:data:`HEARTBEAT_FILE`, silent for :data:`SILENT_S`) on to it, and writes the node's exit
(:data:`EXIT_FILES`) into the run directory, since the supervisor cannot see the exit codes
of processes in other containers.

With ``--telemetry`` (the compose service ``telemetry``: ``rig up --node telemetry``) the
supervisor also waits for the MAVLink bridge, which runs the announced run's ``python -m
bus.telemetry``: as in ``rig up --telemetry`` it is asked to stop once both nodes ended, its
exit and its figures go to ``summary.json`` -> ``telemetry`` and its failure is not the run's.
A bridge service started for a run announced without telemetry ends at once (exit 0).

The supervisor knows a node has ended from its exit file; a node whose status file stops
being rewritten for :data:`SILENT_S` without a final status and without an exit file (its
container was killed) is a failure of that part (:mod:`scripts.rig.run_ending`: ``failed``).
"""

from __future__ import annotations

import json
import socket
import sys
import time
from pathlib import Path

from bus.can_hub import CanHub
from bus.processes import stop_process
from bus.runtime.signals import StopSignals
from bus.status_file import write_json_atomic
from config import load_config
from scripts.rig.node_processes import (
    MONITORS,
    STATUS_FILES,
    node_command,
    read_json,
    spawn,
    status_line,
    terminate,
)
from scripts.rig.prediction import start_prediction
from scripts.rig.rig_options import UpOptions
from scripts.rig.rig_runner import prepare_run, run_time_limit, save_summary
from scripts.rig.run_judge import summarize_run, telemetry_summary
from scripts.rig.stop_policy import NODES_ENDED, PEER_ENDED, SIGNAL, TIMEOUT, StopPolicy

ANNOUNCE = ".run-{rig_id}.json"
"""In ``rig.runs_dir``: the run the supervisor prepared (run dir, scenario, duration, ...)."""
STOP_FILE = "stop_request"
"""In the run directory: the supervisor asks the nodes to stop (a signal, a timeout)."""
EXIT_FILES = {"plant": "plant_exit.json", "flight_computer": "fc_exit.json"}
"""In the run directory: each node's exit, written by its ``rig up --node``."""
BRIDGE = "telemetry"
"""The role of the MAVLink bridge (``rig up --node telemetry``)."""
DASHBOARD = "dashboard"
"""The role of the live dashboard (``rig up --node dashboard``, the compose service
``dashboard``): it runs the announced run's ``python -m bus.dashboard`` (and the run's
predicted critical T beside it) until the supervisor's stop request; the supervisor does not
wait for it."""
ROLE_FILES = {**{r: (EXIT_FILES[r], STATUS_FILES[r]) for r in EXIT_FILES},
              BRIDGE: ("telemetry_exit.json", "telemetry_status.json"),
              DASHBOARD: ("dashboard_exit.json", "dashboard_status.json")}
"""Role -> (exit file, status file) in the run directory, the bridge's and the dashboard's
included."""
SILENT_S = 15.0
"""A running node's status older than this (wall seconds) means its container is gone."""
STATUS_EVERY_S = 5.0
"""The supervisor's status line (container logs are not a terminal: one line each time)."""
HEARTBEAT_FILE = "supervisor_heartbeat.json"
"""In the run directory: rewritten by the supervisor every :data:`HEARTBEAT_S` while it
waits for the nodes (``boot_s``: ``CLOCK_BOOTTIME``, which every container shares)."""
HEARTBEAT_S = 1.0


def supervisor_gone(run_dir: Path) -> str | None:
    """Why the run's supervisor is taken for dead (its heartbeat older than :data:`SILENT_S`),
    or ``None`` (alive, or no heartbeat yet)."""
    beat = read_json(run_dir / HEARTBEAT_FILE)
    if not beat:
        return None
    age = _boot_s() - float(beat.get("boot_s") or 0.0)
    return f"the supervisor's heartbeat is {age:.0f} s old (killed?)" if age > SILENT_S else None


def _boot_s() -> float:
    return time.clock_gettime(time.CLOCK_BOOTTIME)


def process_start_boot_s() -> float:
    """When this process started, in ``CLOCK_BOOTTIME`` seconds (shared by all containers).

    In a container whose first process this is, that is the container's start, which
    compose orders before the supervisor's (``depends_on``).
    """
    import os

    fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[19]) / os.sysconf("SC_CLK_TCK")


def announce_path(cfg) -> Path:
    """Where the supervisor of ``cfg``'s rig announces its run."""
    return Path(cfg.rig.runs_dir).resolve() / ANNOUNCE.format(rig_id=cfg.bus.rig_id)


# ---------------------------------------------------------------------- supervisor
def supervise(opts: UpOptions, stream=None) -> dict:
    """Prepare the run, announce it, wait for the nodes, judge; return the summary.

    Parameters
    ----------
    opts : UpOptions
        As for ``rig up`` (``run_dir``: an explicit run directory, which the nodes must see
        at the same path).
    stream : file, optional
        Where the status line goes (default ``sys.stderr``).
    """
    stream = stream or sys.stderr
    with StopSignals() as stops:  # held until the summary is written
        return _supervise(prepare_run(opts, nodes_here=False), opts, stream, stops.received)


def _supervise(run, opts: UpOptions, stream, interrupted: list[str]) -> dict:
    """:func:`supervise` once the run is prepared; ``interrupted``: the signals received."""
    cfg, run_dir = run.cfg, run.run_dir
    announce = announce_path(cfg)
    hub = None
    started = time.monotonic()
    limit = run_time_limit(cfg, run.duration_s, opts.lockstep)
    try:
        bus = cfg.bus
        if bus.transport == "can" and bus.can.interface == "remote" and bus.can.start_hub:
            hub = CanHub.from_config(bus.can).start()
        write_json_atomic(announce, {
            "run_dir": str(run_dir), "design": str(run.design_path),
            "scenario": run.scenario.name, "duration_s": run.duration_s, "mode": run.mode,
            "config_dir": opts.config_dir, "overrides": run.overrides,
            "telemetry": opts.telemetry,
            # the bridge's own limit; the supervisor stops it once the nodes ended
            "telemetry_duration_s": limit + cfg.rig.stop_grace_s + SILENT_S + 10.0,
            "announced_boot_s": _boot_s(), "supervisor": socket.gethostname()})
        print(f"rig: run {run_dir} announced; waiting for the nodes", file=stream, flush=True)
        exits = _wait_for_nodes(run, opts, stream, interrupted, limit)
    finally:
        announce.unlink(missing_ok=True)
        if hub is not None:
            hub.stop()
        run.claim.release()
    bridge = exits.pop(BRIDGE, None)
    failures = [{"part": role, "cause": info["lost"], "t_s": info.get("t_s", 0.0)}
                for role, info in exits.items() if info.get("lost")]
    summary = summarize_run(run_dir, cfg, run.scenario, run.mode, exits, interrupted,
                            wall_s=time.monotonic() - started, duration_s=run.duration_s,
                            failures=failures)
    if bridge is not None:  # as rig up --telemetry reports it
        status = read_json(run_dir / ROLE_FILES[BRIDGE][1])
        summary["telemetry"] = {"process": bridge, **telemetry_summary(status)}
    save_summary(run_dir, summary, "rig", stream)
    return summary


def _wait_for_nodes(run, opts: UpOptions, stream, interrupted: list[str],
                    limit: float) -> dict:
    """Poll the exit and status files until both nodes (and the bridge) ended; their exits.

    The parts are asked to stop (:func:`request_stop`) once, for the first reason
    :class:`~scripts.rig.stop_policy.StopPolicy` gives (a signal, the run's time limit of
    ``limit`` wall seconds, both nodes ended: the bridge's turn, one node ended and the other
    outlived its grace of ``rig.stop_grace_s`` + 3 s), or else once every part it waits for
    ended (the dashboard service, which it does not wait for, then stops).  A part that has
    not ended :data:`SILENT_S` + 10 s after being asked counts as lost.
    """
    rig = run.cfg.rig
    run_dir = run.run_dir
    roles = [*EXIT_FILES, *([BRIDGE] if opts.telemetry else [])]
    exits: dict[str, dict] = {}
    policy = StopPolicy(limit, rig.stop_grace_s + 3.0)
    start_by = time.monotonic() + 2 * rig.start_timeout_s
    asked_at = None
    next_status = time.monotonic() + STATUS_EVERY_S
    next_beat = 0.0
    while True:
        now = time.monotonic()
        give_up = asked_at is not None and now > asked_at + rig.stop_grace_s + SILENT_S + 10.0
        for role in roles:
            if role not in exits:
                info = _node_end(run_dir, role, now > start_by, give_up)
                if info is not None:
                    exits[role] = info
        if len(exits) == len(roles):
            if asked_at is None:  # what it does not wait for (a dashboard) stops now too
                request_stop(run_dir, "the nodes ended")
            return exits
        signals = [s for s in interrupted if not s.startswith("timeout")]
        reasons = policy.reasons(sum(role in exits for role in EXIT_FILES), len(EXIT_FILES),
                                 signals)
        if reasons and asked_at is None:
            reason = {SIGNAL: f"supervisor got {signals[-1]}" if signals else "",
                      TIMEOUT: f"timeout after {limit:.0f} s", NODES_ENDED: "the nodes ended",
                      PEER_ENDED: "the other node ended"}[reasons[0]]
            if reasons[0] == TIMEOUT:
                interrupted.append(reason)
            request_stop(run_dir, reason)
            asked_at = now
        if opts.status and now >= next_status:
            print(status_line(run_dir), file=stream, flush=True)
            next_status = now + STATUS_EVERY_S
        if now >= next_beat:
            write_json_atomic(run_dir / HEARTBEAT_FILE, {"boot_s": _boot_s()})
            next_beat = now + HEARTBEAT_S
        time.sleep(0.1)


def _node_end(run_dir: Path, role: str, late: bool, give_up: bool) -> dict | None:
    """The node's exit info once it ended (``None`` while it runs or may still start).

    ``late``: the node should have started by now; ``give_up``: it was asked to stop long ago.
    """
    exit_file, status_file = ROLE_FILES[role]
    info = read_json(run_dir / exit_file)
    if info is not None:
        return info
    path = run_dir / status_file
    try:
        age = time.time() - path.stat().st_mtime
    except FileNotFoundError:
        if late:
            return {"returncode": None, "signal": None, "by_runner": False,
                    "lost": f"container never started its node (no {path.name})"}
        return None
    status = read_json(path) or {}
    if (age > SILENT_S or give_up) and not status.get("final"):
        return {"returncode": None, "signal": None, "by_runner": False,
                "t_s": float(status.get("t") or 0.0),
                "lost": f"container stopped reporting at t={status.get('t', 0):.3f} s "
                        f"(status {age:.0f} s old, no exit record: killed or hung?)"}
    if give_up:  # final status but no exit record: the node ended, its container did not say
        return {"returncode": None, "signal": None, "by_runner": False}
    return None


def request_stop(run_dir: Path, reason: str) -> None:
    """Ask the nodes of ``run_dir`` to stop (their ``rig up --node`` forwards SIGTERM)."""
    write_json_atomic(run_dir / STOP_FILE, {"reason": reason, "boot_s": _boot_s()})


# ---------------------------------------------------------------------- node side
def wait_for_announcement(path: Path, since_boot_s: float, stop: list) -> dict | None:
    """The supervisor's announcement made after ``since_boot_s`` (``None`` if stopped first)."""
    while not stop:
        info = read_json(path)
        if info and info.get("announced_boot_s", 0.0) >= since_boot_s \
                and Path(info["design"]).exists():
            return info
        time.sleep(0.1)
    return None


def run_node(role: str, opts: UpOptions, stream=None) -> int:
    """``rig up --node ROLE``: wait for the supervisor's run, run the node, record its exit.

    ``opts.overrides`` are added after the run's own (settings local to this node's host).
    Returns the node's exit code (128 + N for signal N), 0 when stopped before a run came.
    """
    stream = stream or sys.stderr
    since = process_start_boot_s()
    with StopSignals() as stops:
        return _run_node(role, opts, stream, since, stops.received)


def _run_node(role: str, opts: UpOptions, stream, since: float, stop: list[str]) -> int:
    """:func:`run_node` with the signals received in ``stop``."""
    path = announce_path(load_config(opts.config_dir, opts.overrides))
    print(f"rig: {role} waiting for the supervisor's run ({path})", file=stream, flush=True)
    info = wait_for_announcement(path, since, stop)
    if info is None:
        return 0
    run_dir = Path(info["run_dir"])
    if role == BRIDGE and not info.get("telemetry"):
        print(f"rig: the run {run_dir} has no telemetry; {role} ends", file=stream,
              flush=True)
        return 0
    node_opts = UpOptions(config_dir=info.get("config_dir"), scenario=info["scenario"],
                          lockstep=info["mode"] == "lockstep")
    duration = info["telemetry_duration_s"] if role in MONITORS else info["duration_s"]
    command = node_command(role, node_opts, [*info["overrides"], *opts.overrides],
                           run_dir, duration, Path(info["design"]))
    child = spawn(role, command, run_dir)
    predictor = start_prediction(run_dir, (), False) if role == DASHBOARD else None
    print(f"rig: {role} started (pid {child.process.pid}) in {run_dir}", file=stream,
          flush=True)

    def stop_reason() -> str | None:
        gone = supervisor_gone(run_dir)
        if gone:
            return gone
        return "" if stop or (run_dir / STOP_FILE).exists() else None

    try:
        return follow_node(child, run_dir / ROLE_FILES[role][0], stream, stop_reason)
    finally:
        if predictor is not None:
            stop_process(predictor, 5.0)


def follow_node(child, exit_path: Path, stream, stop_reason) -> int:
    """Wait for a node process ``child`` to end, stopping it (SIGTERM, SIGKILL after 30 s)
    once ``stop_reason()`` is not ``None`` (a non-empty reason is printed); write its exit
    to ``exit_path`` and return its exit code (128 + N for signal N)."""
    role = child.role
    try:
        while child.process.poll() is None:
            reason = stop_reason()
            if reason is not None:
                if reason:
                    print(f"rig: {role}: {reason}; stopping the node", file=stream, flush=True)
                terminate(child, timeout=30.0)
                break
            time.sleep(0.1)
    finally:
        terminate(child)
        child.stderr_file.close()
    exit_info = child.exit_info()
    write_json_atomic(exit_path, exit_info)
    print(f"rig: {role} ended: {json.dumps(exit_info)}", file=stream, flush=True)
    code = child.process.returncode
    return 128 - code if code < 0 else code
