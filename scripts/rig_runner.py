"""``rig up``'s engine: start the CAN hub and both node processes, watch them, judge the run.

:func:`run_rig` designs the controller first (the flight-computer process never designs: it
does not import the plant model) and writes the run directory (DESIGN.md "Records"):
``config.json``, ``design.json`` (the stored design the flight computer runs, as
``rig design --save`` writes it), the nodes' ``truth.csv``, ``controls_rx.csv``,
``fc.csv``, event CSVs, bus logs and status files, the processes' stderr, and
``summary.json``.  Every figure of the summary is computed from those
records (:func:`summarize_run`), so a run whose process was killed still gets its figures up
to that moment and a verdict naming what happened (:mod:`scripts.run_ending`: the part, the
cause, the simulated time reached, the exit code).  The runner keeps its own event log,
``rig_events.csv`` (parts started with their PIDs and ended, signals, failures, the verdict),
and watches the CAN hub it started: if the hub ends, it stops the nodes and names the hub.

Control latency (sample -> plant application) is measured by matching each row of the
plant's ``controls_rx.csv`` to the flight computer's ``fc.csv`` row with the same alive
counter sent last before the arrival; both processes stamp ``CLOCK_MONOTONIC``, which one
host shares (on two hosts this figure needs synchronized clocks and is not meaningful).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bus.can_hub import CanHub
from bus.errors import BusError
from bus.ports import PortClaim, claim_ports, free_port_overrides, new_run_id
from bus.runtime.os_scheduling import leave_realtime_cpus, pin_threads
from bus.runtime.records import CsvLog
from bus.runtime.stats import distribution, lateness_summary
from bus.zenoh_transport import read_credentials
from config import load_config
from config.full_config import RigConfig
from config.rig_schema import DEFAULT_SCENARIO
from config.scenario_catalog import Scenario, controller_config, load_scenario
from flight_computer.design_store import save_design
from flight_computer.lqr_design import design_controller
from flight_computer.sampling import setpoint_of
from scripts.run_directory import new_run_dir, write_config, write_json
from scripts.run_ending import exit_code, one_line, run_ending

ROOT = Path(__file__).resolve().parents[1]
NODES = {"plant": "plant_sim", "flight_computer": "flight_computer"}
MODULES = {**NODES, "telemetry": "bus.telemetry"}
"""``python -m`` module of each process ``rig up`` may start (the bridge with --telemetry)."""
DESIGN_FILE = "design.json"
"""The stored controller design of a run (the flight computer's ``--design``)."""
STATUS_FILES = {"plant": "plant_status.json", "flight_computer": "fc_status.json"}
FRAME_KEYS = ("received", "accepted", "lost", "duplicated", "corrupt", "wrong_length",
              "foreign", "replayed")
ALERT_KEYS = ("foreign", "replayed")
"""Frame rejections that mean another run or an intruder is on the bus (the verdict says so)."""
RIG_EVENTS = "rig_events.csv"
"""The runner's own event log: parts started and ended, signals, the hub's death."""
EVENT_COLUMNS = ("t", "mono_s", "kind", "detail")


@dataclass
class UpOptions:
    """What ``rig up`` was asked for.

    Attributes
    ----------
    config_dir : str or None
    overrides : list of str
        ``--set`` strings.
    scenario : str
    duration_s : float or None
        Simulated seconds (default ``rig.duration_s``).
    transport : {"zenoh", "can"} or None
        Overrides ``bus.transport``.
    lockstep : bool
    run_dir : str or None
        Explicit run directory (default ``<rig.runs_dir>/<stamp>-<scenario>-<transport>``).
    status : bool
        Print the live status line on stderr.
    telemetry : bool
        Also run the MAVLink telemetry bridge (``python -m bus.telemetry``) as a third
        process; it is stopped once the two nodes ended.
    role_overrides : dict of str to list of str
        Extra ``--set`` strings for one node only (``rig soak`` points the flight computer
        at the fault proxy).
    node_env : dict of str to str
        Extra environment of the node processes.
    supervisor : object, optional
        ``rig soak``'s hooks: ``start(run_dir, cfg)`` before the nodes, ``tick(children,
        spawn)`` every poll (it may kill and replace a child; it returns the roles it keeps
        down on purpose, which the runner then does not treat as ended) and ``stop()`` after
        the nodes (see :mod:`scripts.soak`).
    """

    config_dir: str | None = None
    overrides: list[str] = field(default_factory=list)
    scenario: str = DEFAULT_SCENARIO
    duration_s: float | None = None
    transport: str | None = None
    lockstep: bool = False
    run_dir: str | None = None
    status: bool = True
    telemetry: bool = False
    role_overrides: dict[str, list[str]] = field(default_factory=dict)
    node_env: dict[str, str] = field(default_factory=dict)
    supervisor: object | None = None


@dataclass
class _Child:
    role: str
    process: subprocess.Popen
    terminated_by_us: bool = False
    stderr_file: object = None

    def exit_info(self) -> dict:
        code = self.process.returncode
        if code is None:
            return {"running": True}
        if code < 0:
            return {"returncode": code, "signal": signal.Signals(-code).name,
                    "by_runner": self.terminated_by_us}
        return {"returncode": code, "signal": None, "by_runner": self.terminated_by_us}


# ---------------------------------------------------------------------- process handling
def node_command(role: str, opts: UpOptions, overrides: list[str], run_dir: Path,
                 duration_s: float, design: Path | None = None) -> list[str]:
    """The command line that starts one node (the flight computer's with ``--design``)."""
    command = [sys.executable, "-m", MODULES[role], "--run-dir", str(run_dir), "--scenario",
               opts.scenario, "--duration", repr(duration_s)]
    if design is not None and role == "flight_computer":
        command += ["--design", str(Path(design).resolve())]
    if opts.config_dir:
        command += ["--config", str(Path(opts.config_dir).resolve())]  # nodes run in ROOT
    for text in [*overrides, *opts.role_overrides.get(role, [])]:
        command += ["--set", text]
    if opts.lockstep:
        command.append("--lockstep")
    return command


def _spawn(role: str, command: list[str], run_dir: Path, env: dict | None = None) -> _Child:
    stderr = (run_dir / f"{role}.stderr.log").open("w")
    process = subprocess.Popen(command, cwd=ROOT, stdin=subprocess.DEVNULL,
                               stdout=(run_dir / f"{role}.stdout.log").open("w"), stderr=stderr,
                               env={**os.environ, **env} if env else None)
    return _Child(role, process, stderr_file=stderr)


def _terminate(child: _Child, timeout: float = 10.0) -> None:
    """SIGTERM the child (its own PID), SIGKILL it if it does not exit in ``timeout``."""
    if child.process.poll() is not None:
        return
    child.terminated_by_us = True
    child.process.terminate()
    try:
        child.process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.process.kill()
        child.process.wait(timeout=timeout)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def status_line(run_dir: Path) -> str:
    """One line: simulated time, V, theta, H, controls, deadline misses (from status files)."""
    plant = _read_json(run_dir / STATUS_FILES["plant"]) or {}
    fc = _read_json(run_dir / STATUS_FILES["flight_computer"]) or {}
    sensors = plant.get("sensors") or {}
    controls = plant.get("controls") or {}
    if not sensors:
        return "rig up: waiting for the plant ..."
    return (f"t={plant.get('t', 0.0):7.2f}s V={sensors.get('airspeed_ft_s', math.nan):7.2f} "
            f"th={sensors.get('pitch_rad', math.nan):+.4f} H={sensors.get('altitude_ft', 0):7.1f}"
            f" de={controls.get('elevator_rad', 0.0):+.3f} df={controls.get('flap_rad', 0.0):+.3f}"
            f" dt={controls.get('throttle', 0.0):.3f} misses plant={plant.get('overruns', 0)}"
            f" fc={fc.get('overruns', 0)} stale={fc.get('stale_samples', 0)}")


def _wait_for_file(path: Path, child: _Child, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists() and child.process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)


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


def prepare_run(opts: UpOptions) -> PreparedRun:
    """Load the config (with the run's id and ports, :func:`isolate_run`), make the run
    directory, write ``config.json`` and ``design.json``; the run's ports are claimed until
    ``claim.release()``."""
    overrides = list(opts.overrides)
    if opts.transport:
        overrides.append(f"bus.transport={opts.transport}")
    cfg, overrides, claim = isolate_run(opts.config_dir, overrides)
    try:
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
    return PreparedRun(cfg, scenario, overrides, run_dir, duration, mode, design_path, claim)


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
    run = prepare_run(opts)
    cfg, scenario, overrides, run_dir = run.cfg, run.scenario, run.overrides, run.run_dir
    duration, mode, design_path = run.duration_s, run.mode, run.design_path
    claim = run.claim
    interrupted: list[str] = []

    def on_signal(signum, _frame):
        interrupted.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    hub = None
    bridge: _Child | None = None
    children: dict[str, _Child] = {}
    log = RunnerLog(run_dir)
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
            _start_nodes(children, opts, overrides, run_dir, duration, design_path, cfg, log,
                         interrupted)
            if opts.telemetry and "flight_computer" in children:
                # it outlives the nodes' start and end; the runner stops it after them
                longest = duration + 2 * cfg.rig.start_timeout_s + cfg.rig.stop_grace_s
                bridge = _spawn("telemetry", node_command("telemetry", opts, overrides,
                                                          run_dir, longest), run_dir)
                log.event("telemetry_started", f"pid {bridge.process.pid}")
            affinity = _leave_plant_cpus(cfg, opts.lockstep, [
                part.pid for part in (hub, bridge and bridge.process) if part is not None])
            _watch(children, cfg, duration, opts, run_dir, stream, interrupted, hub, log)
    finally:
        for child in [*children.values(), *([bridge] if bridge else [])]:
            _terminate(child)
            child.stderr_file.close()
            log.event(f"{child.role}_ended", _exit_text(child.exit_info()))
        if opts.supervisor is not None:
            opts.supervisor.stop()
        if hub is not None:
            hub.stop()
        claim.release()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if affinity is not None:
            os.sched_setaffinity(0, affinity)
    exits = {role: child.exit_info() for role, child in children.items()}
    summary = summarize_run(run_dir, cfg, scenario, mode, exits, interrupted,
                            wall_s=time.monotonic() - started, duration_s=duration,
                            failures=log.failures)
    log.event("verdict", f"{summary['verdict']}: {summary['reason']}")
    log.close()
    summary["events"]["rig"] = log.events
    if bridge is not None:
        summary["telemetry"] = {"process": bridge.exit_info(),
                                **telemetry_summary(_read_json(run_dir / "telemetry_status.json"))}
    write_json(run_dir / "summary.json", summary)
    return summary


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


def isolate_run(config_dir: str | None, overrides: list[str]
                ) -> tuple[RigConfig, list[str], PortClaim]:
    """The run's config with its run id (and free ports with ``bus.free_ports``), and the
    claim of its ports (:mod:`bus.ports`).

    Returns the config, the overrides the nodes get (``bus.run_id=...`` and any port moves
    appended) and the claim, to release when the run is over.

    Raises
    ------
    bus.ports.PortInUse
        A port is held by another run (named with its run id).
    BusError
        Zenoh authentication is enabled without readable credentials.
    """
    cfg = load_config(config_dir, overrides)
    overrides = list(overrides)
    if cfg.bus.free_ports:
        overrides += free_port_overrides(cfg.bus)
    if not any(text.startswith("bus.run_id=") for text in overrides):
        overrides.append(f"bus.run_id={new_run_id()}")
    cfg = load_config(config_dir, overrides)
    if cfg.bus.transport == "zenoh" and cfg.bus.zenoh.auth.enabled:
        read_credentials(cfg.bus.zenoh.auth)  # refuse now, not in both node processes
    return cfg, overrides, claim_ports(cfg.bus, cfg.bus.run_id)


def telemetry_summary(status: dict | None) -> dict:
    """The bridge's verdict, commands and signing counters (rejections) from its status."""
    status = status or {}
    return {key: status.get(key) for key in ("verdict", "reason", "commands", "signing",
                                             "alerts", "rates_hz")}


class RunnerLog:
    """The runner's event log (:data:`RIG_EVENTS`) and the failures it saw.

    ``t`` of an event is the simulated time reached at that moment (the newer of the two
    nodes' status files).

    Parameters
    ----------
    run_dir : path
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self._log = CsvLog(self.run_dir / RIG_EVENTS, EVENT_COLUMNS, 0.0, text=("kind", "detail"))
        self.events: list[dict] = []
        self.failures: list[dict] = []
        """``part``, ``cause``, ``t_s`` of each part that broke (first first)."""

    def t(self) -> float:
        """The simulated time reached (newest of the two status files)."""
        times = [float((_read_json(self.run_dir / name) or {}).get("t") or 0.0)
                 for name in STATUS_FILES.values()]
        return max(times)

    def event(self, kind: str, detail: str) -> None:
        """Write one event (flushed at once)."""
        row = {"t": self.t(), "mono_s": time.monotonic(), "kind": kind, "detail": detail}
        self.events.append(row)
        self._log.write(row)
        self._log.flush()

    def fail(self, part: str, cause: str) -> None:
        """Record that ``part`` broke (and the event ``<part>_failed``)."""
        t = self.t()
        self.failures.append({"part": part, "cause": cause, "t_s": t})
        self.event(f"{part}_failed", cause)

    def close(self) -> None:
        """Close the file."""
        self._log.close()


def _exit_text(info: dict) -> str:
    if info.get("running"):
        return "still running"
    how = (f"killed by {info['signal']}" if info.get("signal")
           else f"exited with code {info['returncode']}")
    return how + (" (stopped by rig up)" if info.get("by_runner") else "")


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
                 interrupted: list[str]) -> None:
    """The plant, then (once its transport is open, and unless ``rig up`` was interrupted
    meanwhile) the flight computer."""
    plant = children["plant"] = _spawn(
        "plant", node_command("plant", opts, overrides, run_dir, duration), run_dir,
        opts.node_env)
    log.event("plant_started", f"pid {plant.process.pid}")
    _wait_for_file(run_dir / STATUS_FILES["plant"], plant, cfg.rig.start_timeout_s)
    if (_read_json(run_dir / STATUS_FILES["plant"]) or {}).get("final"):
        try:  # the plant ended already (its transport did not open): let it exit
            plant.process.wait(timeout=cfg.rig.stop_grace_s + 3.0)
        except subprocess.TimeoutExpired:
            pass
    if plant.process.poll() is not None or interrupted:
        return  # the plant could not start (nothing for a flight computer to join), or Ctrl-C
    fc = children["flight_computer"] = _spawn(
        "flight_computer",
        node_command("flight_computer", opts, overrides, run_dir, duration, design_path),
        run_dir, opts.node_env)
    log.event("flight_computer_started", f"pid {fc.process.pid}")


def _watch(children: dict[str, _Child], cfg: RigConfig, duration: float, opts: UpOptions,
           run_dir: Path, stream, interrupted: list[str], hub: CanHub | None,
           log: RunnerLog) -> None:
    """Poll the children until both ended; forward a Ctrl-C/SIGTERM; stop a lone survivor.

    The CAN hub the runner started is watched too: if it ends, the run is lost (both nodes
    talk only through it), so the nodes are stopped and the hub is named as the failure.
    """
    rig = cfg.rig
    limit = run_time_limit(cfg, duration, opts.lockstep)
    deadline = time.monotonic() + limit
    next_status = 0.0
    tty = hasattr(stream, "isatty") and stream.isatty()
    forwarded = False
    held: set = set()
    hub_lost = False
    while True:
        if opts.supervisor is not None:
            held = opts.supervisor.tick(children, _spawn)
        alive = [c for c in children.values() if c.process.poll() is None]
        if hub is not None and not hub_lost and hub.poll() is not None:
            # checked before the nodes' end: they may notice the loss and exit first
            hub_lost = True
            log.fail("hub", f"process (pid {hub.pid}, {hub.url}) {_exit_text(hub.exit_info())}"
                            f" at t={log.t():.3f} s")
            _stop_all(alive)
        if not alive:
            break
        if interrupted and not forwarded:
            forwarded = True
            log.event("signal", f"rig up got {interrupted[0]}; stopping the nodes")
            _stop_all(alive)
        if len(alive) + len(held - {c.role for c in alive}) < len(children):
            # one node ended: give the other its grace, then stop it
            for child in alive:
                try:
                    child.process.wait(timeout=rig.stop_grace_s + 3.0)
                except subprocess.TimeoutExpired:
                    _terminate(child)
            continue
        if time.monotonic() > deadline:
            for child in alive:
                _terminate(child)
            log.fail("runner", f"timeout: the nodes did not end within {limit:.0f} s")
            continue
        if opts.status and time.monotonic() >= next_status:
            line = status_line(run_dir)
            stream.write(("\r" + line + "   ") if tty else line + "\n")
            stream.flush()
            next_status = time.monotonic() + rig.status_period_s
        time.sleep(0.05)
    if opts.status and tty:
        stream.write("\n")


def _stop_all(children: list[_Child]) -> None:
    """SIGTERM every child (by its PID) without waiting; the watch loop waits."""
    for child in children:
        child.terminated_by_us = True
        child.process.terminate()


# ---------------------------------------------------------------------- records -> figures
def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Numeric columns of a record (blank -> NaN); a torn last line is dropped.

    Non-numeric columns (``saturated``) are returned as arrays of strings.
    """
    if not path.exists():
        return {}
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return {}
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    columns: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        values = [r[i] for r in body]
        try:
            columns[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            columns[name] = np.array(values, dtype=object)
    return columns


def match_controls(fc: dict, rx: dict) -> dict[str, np.ndarray]:
    """Pair each plant reception with the flight computer's send of the same counter.

    Returns arrays ``sample_to_apply``, ``sample_to_rx``, ``send_to_rx`` [s] (one per
    matched reception) and ``unmatched`` (count, as a 0-d array).
    """
    out = {"sample_to_apply": [], "sample_to_rx": [], "send_to_rx": []}
    unmatched = 0
    if not fc or not rx or "sent_mono_s" not in fc:
        return {k: np.array(v) for k, v in out.items()} | {"unmatched": np.array(0)}
    sent = fc["sent_mono_s"]
    order = np.argsort(sent)
    sent_sorted = sent[order]
    for counter, rx_s, applied_s in zip(rx["counter"], rx["rx_mono_s"], rx["applied_mono_s"],
                                        strict=True):
        last = int(np.searchsorted(sent_sorted, rx_s, side="right"))
        found = None
        for j in range(last - 1, max(-1, last - 17), -1):
            row = order[j]
            if fc["counter"][row] == counter:
                found = row
                break
        if found is None:
            unmatched += 1
            continue
        out["sample_to_apply"].append(applied_s - fc["sample_mono_s"][found])
        out["sample_to_rx"].append(rx_s - fc["sample_mono_s"][found])
        out["send_to_rx"].append(rx_s - sent[found])
    return {k: np.array(v) for k, v in out.items()} | {"unmatched": np.array(unmatched)}


def _frames(status: dict | None, late: dict[str, int]) -> dict:
    if not status or not status.get("frames"):
        return {}
    table = {}
    for name, stats in status["frames"].items():
        if stats.get("received", 0) or name in late:
            row = {k: stats.get(k, 0) for k in FRAME_KEYS}
            row["corrupt"] += row.pop("wrong_length") + stats.get("unknown", 0)
            row["rejected"] = row["received"] - row["accepted"]  # every check, summed
            row["late"] = late.get(name, 0)
            table[name] = row
    return table


def frame_alerts(frames: dict) -> dict:
    """Foreign and replayed frames over both receivers, and the verdict's note about them.

    Returns
    -------
    dict
        ``foreign``, ``replayed`` (totals), ``by_frame`` (``"<side> <frame>"`` -> counts, only
        frames that had any) and ``note`` (empty when there were none).
    """
    totals = dict.fromkeys(ALERT_KEYS, 0)
    by_frame = {}
    for side, table in frames.items():
        for name, row in table.items():
            counts = {k: row.get(k, 0) for k in ALERT_KEYS}
            if any(counts.values()):
                by_frame[f"{side} {name}"] = counts
                for key, value in counts.items():
                    totals[key] += value
    note = ""
    if any(totals.values()):
        where = ", ".join(f"{k}: {', '.join(f'{n} {c}' for n, c in v.items() if c)}"
                          for k, v in by_frame.items())
        note = (f"bus: {totals['foreign']} foreign and {totals['replayed']} replayed frame(s) "
                f"rejected ({where}): another run or an intruder is on the bus")
    return {**totals, "by_frame": by_frame, "note": note}


def _response(cfg: RigConfig, scenario: Scenario, truth: dict, fc: dict, h: float,
              mode: str, diverged: str | None, commanded: dict | None = None) -> dict | None:
    from plant_sim.plant_factory import design_trim
    from scripts.metrics import summarize

    if not truth or not fc or len(fc.get("t", [])) < 2:
        return None
    t = fc["t"]
    if mode == "lockstep":
        index = np.arange(min(len(t), len(truth["t"])))
    else:
        index = np.clip(np.round(t / h).astype(int), 0, len(truth["t"]) - 1)
    t = t[: len(index)]
    states = np.column_stack([truth[n][index] for n in ("alpha", "V", "theta", "q", "H")])
    reference = design_trim(cfg, scenario)
    scenario_setpoint = setpoint_of(reference.x, scenario)
    setpoint = (scenario_setpoint.V_ref, scenario_setpoint.theta_ref)
    accepted = commanded.get("accepted") if commanded else None
    if accepted is not None and np.nansum(accepted) > 1:  # a ground station moved it
        last = np.flatnonzero(accepted == 1)[-1]
        setpoint = (float(commanded["V_ref"][last]), float(commanded["theta_ref"][last]))
    commands = np.column_stack([fc["elevator_rad"], fc["flap_rad"],
                                fc["throttle"] - reference.u[2]])[: len(index)]
    flags = fc.get("saturated", np.array([""] * len(t), dtype=object))[: len(index)]
    saturated = np.array([[n in str(f).split("|") for n in ("elevator_rad", "flap_rad",
                                                            "throttle")] for f in flags])
    result = summarize(t, states, setpoint, commands, saturated, cfg.simulation.response,
                       diverged).as_dict()
    result["final"] = {"V_ft_s": float(states[-1, 1]), "theta_rad": float(states[-1, 2]),
                       "H_ft": float(states[-1, 4])}
    result["setpoint"] = {"V_ft_s": setpoint[0], "theta_rad": setpoint[1]}
    return result


def _budget_reasons(cfg: RigConfig, timing: dict, tau: float) -> list[str]:
    budgets = cfg.rig.budgets
    step = timing["plant_step"]
    reasons = []

    def check(value, limit, text):
        if value is not None and limit is not None and value > limit:
            reasons.append(f"{text} {value * 1e3:.3f} ms > {limit * 1e3:.3f} ms")

    check(step["p99_s"], budgets.lateness_p99_s, "plant lateness p99")
    check(step["p999_s"], budgets.lateness_p999_s, "plant lateness p99.9")
    check(step["max_s"], budgets.lateness_max_s, "plant lateness max")
    fraction = step.get("overrun_fraction")
    if fraction is not None and fraction > budgets.overrun_fraction:
        reasons.append(f"plant overruns {fraction:.4%} > {budgets.overrun_fraction:.4%}")
    check(timing["fc_sample"]["p99_s"], budgets.fc_jitter_p99_s, "FC jitter p99")
    latency = timing["control_latency"]["sample_to_apply"]["p99_s"]
    if latency is not None and budgets.control_latency_p99_s is not None:
        check(latency - tau, budgets.control_latency_p99_s, "control latency beyond tau p99")
    return reasons


def summarize_run(run_dir: Path, cfg: RigConfig, scenario: Scenario, mode: str, exits: dict,
                  interrupted: list[str] | None = None, wall_s: float | None = None,
                  duration_s: float | None = None, failures: list[dict] | None = None) -> dict:
    """Every figure and the verdicts of one run, from its records (see the module).

    A run that did not reach its end gets the verdict of :func:`scripts.run_ending.run_ending`
    (``ended_by`` names the part, the cause and the simulated time), else its response's.
    """
    run_dir = Path(run_dir)
    law = controller_config(cfg, scenario).controller.law
    T, tau, h = law.sample_time_s, law.computation_delay_s, cfg.simulation.plant_step_s
    truth = read_csv(run_dir / "truth.csv")
    fc = read_csv(run_dir / "fc.csv")
    rx = read_csv(run_dir / "controls_rx.csv")
    statuses = {role: _read_json(run_dir / name) or {} for role, name in STATUS_FILES.items()}
    last_t = {"plant": float(truth["t"][-1]) if truth.get("t") is not None and len(truth["t"])
              else 0.0,
              "flight_computer": float(fc["t"][-1]) if fc.get("t") is not None and len(fc["t"])
              else 0.0}
    recorded_t = dict(last_t)
    for role, status in statuses.items():  # the status file may be newer than the CSV
        last_t[role] = max(last_t[role], float(status.get("t") or 0.0))
    timing: dict = {"mode": mode}
    late: dict[str, int] = {}
    if mode == "realtime":
        latency = match_controls(fc, rx)
        ages = fc.get("sensor_age_s", np.array([]))
        stale = int(np.nansum(fc.get("stale", np.array([]))))
        timing.update(
            plant_step=lateness_summary(truth.get("lateness_s", np.array([])), h,
                                        truth.get("overrun")),
            fc_sample={**lateness_summary(fc.get("jitter_s", np.array([])), T,
                                          fc.get("overrun")),
                       "skipped_samples": int(np.nansum(fc.get("skipped", np.array([])))),
                       "gaps": int(np.sum(fc.get("skipped", np.array([])) > 0))},
            sensor_age={**distribution(ages), "stale_samples": stale,
                        "stale_limit_s": statuses["flight_computer"].get("stale_limit_s")},
            control_latency={
                "sample_to_apply": distribution(latency["sample_to_apply"]),
                "sample_to_rx": distribution(latency["sample_to_rx"]),
                "send_to_rx": distribution(latency["send_to_rx"]),
                "computation_delay_s": tau, "matched": int(latency["sample_to_apply"].size),
                "unmatched": int(latency["unmatched"]),
                "method": "alive counter + CLOCK_MONOTONIC shared by both processes on one "
                          "host; application is at the next plant step boundary",
            },
        )
        late = {"controls": int((latency["sample_to_apply"] > T).sum()), "sensors": stale}
        reasons = _budget_reasons(cfg, timing, tau)
        if not timing["plant_step"]["count"] or not timing["fc_sample"]["count"]:
            timing_verdict = "not_available"
            reasons.append("no real-time steps or samples were recorded")
        else:
            timing_verdict = "budget_exceeded" if reasons else "ok"
    else:
        fc_wall = statuses["flight_computer"].get("wall_s")
        sim = last_t["flight_computer"]
        timing["speed_factor"] = (sim / fc_wall) if fc_wall else None
        timing["fc_wall_s"] = fc_wall
        timing["retries_used"] = statuses["flight_computer"].get("retries_used")
        reasons, timing_verdict = [], "not_applicable"
    diverged = statuses["plant"].get("reason") if statuses["plant"].get(
        "verdict") == "diverged" else None
    response = _response(cfg, scenario, truth, fc, h, mode, diverged,
                         read_csv(run_dir / "setpoints.csv"))
    verdict, reason = (response["verdict"], response["reason"]) if response else (
        "aborted", "no closed-loop samples recorded")
    end_s = round(duration_s / T) * T if duration_s is not None else None
    ending = run_ending(exits, statuses, last_t, run_dir, failures, interrupted, end_s, T)
    if ending is not None:
        verdict, reason = ending.verdict, ending.reason
    expected = scenario.expected_verdict.get(law.measurement)
    frames = {"plant_rx": _frames(statuses["plant"], {"controls": late.get("controls", 0)}
                                  if late else {}),
              "fc_rx": _frames(statuses["flight_computer"],
                               {"sensors": late.get("sensors", 0)} if late else {})}
    alerts = frame_alerts(frames)
    if alerts["note"]:
        reason = f"{reason}; {alerts['note']}" if reason else alerts["note"]
    return {
        "run_dir": str(run_dir), "run_id": cfg.bus.run_id, "scenario": scenario.name,
        "mode": mode,
        "transport": cfg.bus.transport, "duration_s": duration_s,
        "sim_time_s": last_t, "recorded_until_s": recorded_t, "wall_s": wall_s, "sample_time_s": T,
        "computation_delay_s": tau, "plant_step_s": h,
        "verdict": verdict, "reason": reason, "expected_verdict": expected,
        "ended_by": ending.as_dict() if ending is not None else None,
        "exit_code": exit_code(verdict),
        "timing_verdict": timing_verdict, "timing_reasons": reasons,
        "interrupted": interrupted or [], "processes": exits,
        "node_verdicts": {r: {"verdict": s.get("verdict"), "reason": s.get("reason")}
                          for r, s in statuses.items()},
        "timing": timing,
        "frames": frames, "frame_alerts": alerts,
        "scheduling": {r: s.get("scheduling") for r, s in statuses.items()},
        "budgets": cfg.rig.budgets.model_dump(),
        "events": {r: s.get("events", []) for r, s in statuses.items()},
        "response": response,
    }


# ---------------------------------------------------------------------- closing table
def _ms(value) -> str:
    return "-" if value is None else f"{value * 1e3:.3f}"


def closing_table(summary: dict) -> str:
    """The table ``rig up`` prints at the end (figures in ms unless stated)."""
    lines = [f"run       {summary['run_dir']}",
             f"scenario  {summary['scenario']}  ({summary['mode']} over {summary['transport']})",
             f"verdict   {summary['verdict']}: {summary['reason']}"
             + (f"  (expected {summary['expected_verdict']})"
                if summary.get("expected_verdict") and not summary.get("ended_by") else ""),
             f"timing    {summary['timing_verdict']}"
             + ("".join(f"\n          - {r}" for r in summary["timing_reasons"]))]
    timing = summary["timing"]
    if summary["mode"] == "realtime":
        step, fc = timing["plant_step"], timing["fc_sample"]
        age, lat = timing["sensor_age"], timing["control_latency"]["sample_to_apply"]
        lines += [
            "                        p50      p99    p99.9      max   count  overruns",
            f"plant step lateness {_ms(step['p50_s']):>8} {_ms(step['p99_s']):>8} "
            f"{_ms(step['p999_s']):>8} {_ms(step['max_s']):>8} {step['count']:>7} "
            f"{step['overruns']:>5} ({(step['overrun_fraction'] or 0):.3%})",
            f"FC sample jitter    {_ms(fc['p50_s']):>8} {_ms(fc['p99_s']):>8} "
            f"{_ms(fc['p999_s']):>8} {_ms(fc['max_s']):>8} {fc['count']:>7} "
            f"{fc['overruns']:>5}  skipped {fc.get('skipped_samples', 0)} in "
            f"{fc.get('gaps', 0)} gap(s)",
            f"sensor age          {_ms(age['p50_s']):>8} {_ms(age['p99_s']):>8} "
            f"{_ms(age['p999_s']):>8} {_ms(age['max_s']):>8} {age['count']:>7}  "
            f"stale {age['stale_samples']}",
            f"control latency     {_ms(lat['p50_s']):>8} {_ms(lat['p99_s']):>8} "
            f"{_ms(lat['p999_s']):>8} {_ms(lat['max_s']):>8} {lat['count']:>7}  "
            f"(sample -> plant, tau {_ms(summary['computation_delay_s'])})",
        ]
    else:
        speed = timing.get("speed_factor")
        lines.append(f"lockstep  speed factor {speed:.1f}x real time" if speed else
                     "lockstep  speed factor -")
    lines.append("frames            received  lost  dup  corrupt  late  foreign  replayed"
                 "  rejected")
    for side, table in summary["frames"].items():
        for name, row in table.items():
            lines.append(f"  {side + ' ' + name:<16}{row['received']:>8}{row['lost']:>6}"
                         f"{row['duplicated']:>5}{row['corrupt']:>9}{row['late']:>6}"
                         f"{row.get('foreign', 0):>9}{row.get('replayed', 0):>10}"
                         f"{row.get('rejected', 0):>10}")
    for role, sched in summary["scheduling"].items():
        if sched:
            notes = "; ".join(sched.get("notes") or [])
            lines.append(f"sched {role:<16} {sched.get('policy')} "
                         f"cpus={sched.get('affinity')} {notes}".rstrip())
    return "\n".join(lines)
