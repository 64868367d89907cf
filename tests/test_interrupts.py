"""Every long-running ``rig`` subcommand, signalled in the middle of its work, keeps what
finished, says it was interrupted, exits 3 and prints no traceback.

Each case starts the real console script, waits until its work has visibly started (a file
in its run directory, or a progress line), sends one real signal to its PID and checks the
exit code, the error output and the files left on disk.  The three stop signals take one
handler (:data:`bus.runtime.signals.STOP_SIGNALS`, checked here for each of them in-process),
so each subcommand gets one of them, and each signal reaches three subcommands.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import pytest

from bus.ports import free_port
from tests.rig_cli import start_rig, zenoh_sets

SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
START_TIMEOUT_S = 240.0
"""Longest wait for a subcommand's work to start (imports, JIT, a Dask cluster) [s]."""
END_TIMEOUT_S = 240.0


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _status_t(name: str, t_min: float):
    return lambda run, err: _json(run / name).get("t", 0.0) >= t_min


def _lines(name: str, count: int):
    def ready(run, err):
        try:
            return len((run / name).read_text().splitlines()) >= count
        except OSError:
            return False
    return ready


def _progress(text: str):
    return lambda run, err: text in err


def _summary(name: str, **expected):
    def check(run):
        data = _json(run / name)
        for key, value in expected.items():
            assert data.get(key) == value, (key, data.get(key))
        return data
    return check


def _rig_summary(run):
    data = _summary("summary.json", verdict="interrupted")(run)
    assert data["ended_by"]["part"] == "runner", data["ended_by"]
    assert (run / "truth.csv").stat().st_size > 0


def _offline(run):
    data = _summary("summary.json", verdict="interrupted", interrupted=True)(run)
    assert "interrupted by SIG" in data["reason"]
    assert len((run / "truth.csv").read_text().splitlines()) >= 2  # header + a sample


def _sweep(run):
    data = _json(run / "sweep.json")
    assert data["interrupted"] in SIGNALS and len(data["rows"]) >= 1, data


def _envelope(run):
    data = _json(run / "envelope.json")
    assert data["interrupted"] is True
    rows = data["sweep"]["single"]["V"]["rows"]
    assert any(r["class"] != "not_run" for r in rows), rows


def _campaign(run):
    data = _summary("summary.json", interrupted=True)(run)
    assert data["finished_runs"] >= 1
    assert len((run / "results.jsonl").read_text().splitlines()) == data["finished_runs"]


def _soak(run):
    assert _json(run / "soak.json")["rig_summary"]["verdict"] == "interrupted"


def _telemetry(run):
    status = _json(run / "telemetry_status.json")
    assert status["final"] is True and status["verdict"] == "stopped", status


def _cases() -> dict:
    """name -> (arguments after ``rig`` with ``{run}``, work started?, check of the disk), for
    every name of :data:`NAMES`."""
    zenoh = zenoh_sets()
    return {
        "up": (["up", "--duration", "60", "--quiet", "--run-dir", "{run}", *zenoh],
               _status_t("fc_status.json", 0.5), _rig_summary),
        "up-lockstep": (["up", "--lockstep", "--duration", "600", "--quiet", "--run-dir",
                         "{run}", *zenoh], _status_t("fc_status.json", 1.0), _rig_summary),
        "simulate": (["simulate", "--duration", "40000", "--run-dir", "{run}"],
                     lambda run, err: (run / "config.json").exists(), _offline),
        "scenario": (["scenario", "perturbation", "--duration", "40000", "--run-dir", "{run}"],
                     lambda run, err: (run / "config.json").exists(), _offline),
        # 61 points: a fast host ran 7 of them in under a second, before the signal came
        "sweep": (["sweep", "--from", "0.02", "--to", "0.14", "--step", "0.002", "--duration",
                   "20", "--workers", "1", "--run-dir", "{run}"], _progress(" 1/"), _sweep),
        "envelope": (["envelope", "--axes", "V", "--points", "30", "--workers", "1",
                      "--duration", "20", "--run-dir", "{run}"], _progress(" 1/"),
                     _envelope),
        "soak": (["soak", "--duration", "60", "--quiet", "--run-dir", "{run}"],
                 _status_t("fc_status.json", 0.5), _soak),
        "campaign": (["campaign", "thesis_xcg", "--runs", "200", "--workers", "1",
                      "--duration", "20", "--no-progress", "--run-dir", "{run}"],
                     _lines("results.jsonl", 1), _campaign),
        "telemetry": (["telemetry", "--run-dir", "{run}", "--gcs",
                       f"udpout:127.0.0.1:{free_port()}", *zenoh],
                      lambda run, err: (run / "telemetry_events.csv").exists(), _telemetry),
    }


NAMES = ("up", "up-lockstep", "simulate", "scenario", "sweep", "envelope", "soak", "campaign",
         "telemetry")
CASES = [(name, SIGNALS[i % len(SIGNALS)]) for i, name in enumerate(NAMES)]
"""Each subcommand with one signal, every signal on three subcommands."""


def _plant_side(arguments: list[str]):
    """A Zenoh peer listening where the bridge of ``arguments`` connects (the plant's side of
    a running rig, which the bridge joins)."""
    from bus.backends import open_transport
    from config.bus_schema import BusConfig

    endpoints = json.loads(arguments[arguments.index("--set") + 1].partition("=")[2])
    bus = BusConfig.model_validate({"transport": "zenoh",
                                    "zenoh": {"listen": endpoints, "connect": endpoints}})
    return open_transport(bus, "plant")


@pytest.mark.parametrize("signame", SIGNALS)
def test_every_stop_signal_interrupts_the_rig_command_and_sets_a_node_s_stop(signame):
    """One handler for the three signals: :class:`StopSignals` raises :class:`Interrupted`
    naming the signal, and a node's :func:`stop_on_signals` event is set naming it."""
    import os

    from bus.runtime.signals import Interrupted, StopSignals, stop_on_signals

    signum = getattr(signal, signame)
    with pytest.raises(Interrupted) as caught, StopSignals(raising=True):
        os.kill(os.getpid(), signum)
        time.sleep(1.0)  # the handler runs between two bytecodes, long before this ends
    assert caught.value.signal_name == signame
    previous = signal.getsignal(signum)
    try:
        stop = stop_on_signals((signum,))
        os.kill(os.getpid(), signum)
        assert stop.wait(1.0) and stop.signal_name == signame
    finally:
        signal.signal(signum, previous)


@pytest.mark.parametrize(("name", "signame"), CASES)
def test_signal_in_the_middle_keeps_what_finished_and_exits_3(name, signame, tmp_path):
    arguments, started, check = _cases()[name]  # free ports picked now, not at collection
    run = tmp_path / "run"
    peer = _plant_side(arguments) if name == "telemetry" else None
    process = start_rig(*(a.replace("{run}", str(run)) for a in arguments))
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(iter(process.stderr.readline, "")),
                              daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not started(run, "".join(err)):
            assert process.poll() is None, f"ended before its work started: {''.join(err)}"
            assert time.monotonic() < deadline, f"work never started: {''.join(err)}"
            time.sleep(0.05)
        process.send_signal(getattr(signal, signame))
        out, _ = process.communicate(timeout=END_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        if peer is not None:
            peer.close()
    reader.join(timeout=10)
    stderr = "".join(err)
    print(f"rig {name} <- {signame}: exit {process.returncode}\n{stderr[-2000:]}")
    assert process.returncode == 3, stderr
    assert "Traceback" not in stderr + out and "SystemError" not in stderr
    check(run)
