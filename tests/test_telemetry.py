"""The MAVLink 2 telemetry bridge against real clients: separate processes over UDP loopback.

Two short ``rig up --telemetry`` runs (free Zenoh and UDP ports):

* unsigned: a pymavlink ground-station process counts the streams, lists the parameters,
  changes the speed (MAV_CMD_DO_CHANGE_SPEED), sets THETA_REF and sends an out-of-envelope
  speed; the test process itself puts an out-of-envelope ``setpoint`` frame on the bus, which
  the flight computer must refuse on its own;
* signed (key from the environment): MAVProxy, headless, is the ground station with the key
  and changes the speed; then unsigned, wrongly signed and replayed commands from pymavlink
  processes are rejected and counted in ``summary.json``.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bus.runtime.records import read_csv
from bus.telemetry.messages import FT
from config import load_config
from tests.rig_cli import LOADED_HOST_SETS, start_up, zenoh_endpoint_sets

GCS = Path(__file__).with_name("mavlink_gcs.py")
KEY_PASSPHRASE = "hilrig-test-passphrase"
TRIM_V = 190.66


def free_udp_port() -> int:
    """A UDP port nobody holds on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def start_telemetry_rig(run_dir: Path, duration: float, gcs_port: int, env: dict | None = None,
                        sets: tuple[str, ...] = ()):
    """``rig up --telemetry`` in the background (with ``sets`` too); returns the process and
    the settings it runs with (the loaded host's and its own ``--set`` texts)."""
    sets = [*zenoh_endpoint_sets(), f"telemetry.gcs=udpout:127.0.0.1:{gcs_port}", *sets]
    process = start_up(run_dir, duration, "--telemetry", "--scenario", "probe",
                       *(arg for text in sets for arg in ("--set", text)), json_out=True,
                       env=env, stderr=subprocess.DEVNULL)
    return process, [*LOADED_HOST_SETS, *sets]


def ground_station(port: int, plan: list, key: str | None = None, timeout: float = 120,
                   accept_any: bool = False) -> dict:
    """Run the pymavlink ground-station process with ``plan``; its JSON result."""
    command = [sys.executable, str(GCS), f"udpin:127.0.0.1:{port}", json.dumps(plan)]
    if key:
        command += ["--key", key] + (["--accept-any"] if accept_any else [])
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def summary_at_end(process: subprocess.Popen, run_dir: Path) -> dict:
    """Wait for the rig; its summary."""
    out, _ = process.communicate(timeout=180)
    assert process.returncode == 0, out
    return json.loads((run_dir / "summary.json").read_text())


def sha256_hex(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()


@pytest.fixture(scope="module")
def unsigned_run(tmp_path_factory):
    """One rig run driven by a pymavlink ground station (see the module)."""
    run_dir = tmp_path_factory.mktemp("tlm") / "run"
    port = free_udp_port()
    process, sets = start_telemetry_rig(run_dir, 26.0, port)
    try:
        gcs = ground_station(port, [
            {"wait": "HEARTBEAT", "timeout": 60}, {"active": 60}, {"sleep": 0.5},
            {"count": 5.0}, {"param_list": True},
            {"speed": (TRIM_V + 5.0) * FT}, {"param_set": ["THETA_REF", 0.01]},
            {"speed": 100.0}, {"sleep": 1.0}])
        bus_refused = inject_setpoint(sets, run_dir, 260.0, 0.0)
    finally:
        summary = summary_at_end(process, run_dir)
    return {"gcs": gcs, "summary": summary, "run_dir": run_dir, "bus_refused": bus_refused}


def inject_setpoint(sets: list[str], run_dir: Path, V: float, theta: float) -> dict:
    """Put a ``setpoint`` frame straight on the bus (as a rogue bridge would), with the
    run's own id (from its ``config.json``), so that only the envelope check can stop it."""
    from bus.backends import open_transport
    from bus.catalog import Catalog
    from bus.codec import FrameEncoder

    run_id = json.loads((run_dir / "config.json").read_text())["bus"]["run_id"]
    cfg = load_config(None, [*sets, f"bus.run_id={run_id}"])
    encoder = FrameEncoder(Catalog.from_config(cfg.bus))
    values = {"airspeed_ft_s": V, "pitch_rad": theta}
    with open_transport(cfg.bus, "telemetry") as transport:
        assert transport.wait_connected(cfg.rig.start_timeout_s), "no link to the rig's bus"
        time.sleep(1.0)  # the client session's routes
        for _ in range(3):
            transport.send(encoder.encode("setpoint", values))
            time.sleep(0.1)
        time.sleep(0.5)
    return values


def test_streams_arrive_at_their_rates(unsigned_run, cfg):
    step = next(s for s in unsigned_run["gcs"]["steps"] if "count" in s["step"])
    rates = cfg.telemetry.rates.model_dump()
    window = step["window_s"]
    per_message = {"named_value_float": 8}  # NAMED_VALUE_FLOAT: one per name per period
    for name, rate in rates.items():
        seen = step["counts"].get(name.upper(), 0) / window / per_message.get(name, 1)
        print(f"{name:22s} configured {rate:5.1f} Hz  measured {seen:5.2f} Hz over {window:.2f} s")
        assert 0.5 * rate <= seen <= 1.5 * rate + 0.5, name


def test_parameters_are_listed_in_si_units(unsigned_run):
    params = next(s for s in unsigned_run["gcs"]["steps"] if "param_list" in s["step"])["params"]
    print(params)
    assert set(params) >= {"V_REF", "THETA_REF", "SR_ATTITUDE", "SR_VFR_HUD"}
    assert params["V_REF"] == pytest.approx(TRIM_V * FT, abs=0.05)  # m/s, in force
    assert params["SR_ATTITUDE"] == 10.0


def test_change_speed_moves_the_aircraft(unsigned_run):
    ack = next(s for s in unsigned_run["gcs"]["steps"]
               if "speed" in s["step"] and s["step"]["speed"] < 90)["ack"]
    assert ack["result"] == 0  # MAV_RESULT_ACCEPTED
    rows = read_csv(unsigned_run["run_dir"] / "setpoints.csv")
    taken = np.flatnonzero((rows["accepted"] == 1) & (np.abs(rows["V_ref"] - TRIM_V - 5) < 0.1))
    assert taken.size >= 1, rows  # the first: the speed change (then THETA_REF keeps it)
    t_effect = rows["t"][taken[0]]
    fc = read_csv(unsigned_run["run_dir"] / "fc.csv")
    before = fc["V_meas"][fc["t"] < t_effect][-20:].mean()
    end = fc["V_meas"][fc["t"] > fc["t"][-1] - 2.0].mean()
    print(f"V_ref +5 ft/s at t={t_effect:.2f} s: V {before:.2f} -> {end:.2f} ft/s "
          f"(V_ref {rows['V_ref'][taken[0]]:.3f})")
    assert fc["t"][-1] - t_effect > 10.0
    assert abs(end - rows["V_ref"][taken[0]]) < 1.0
    assert end - before > 3.0


def test_param_set_round_trips_and_takes_effect(unsigned_run):
    value = next(s for s in unsigned_run["gcs"]["steps"] if "param_set" in s["step"])["value"]
    assert value == pytest.approx(0.01, abs=3e-4)  # one LSB of the setpoint frame
    rows = read_csv(unsigned_run["run_dir"] / "setpoints.csv")
    assert np.any((rows["accepted"] == 1) & (np.abs(rows["theta_ref"] - 0.01) < 3e-4))
    fc = read_csv(unsigned_run["run_dir"] / "fc.csv")
    theta_end = fc["theta_meas"][fc["t"] > fc["t"][-1] - 2.0].mean()
    print(f"theta at the end {theta_end:.4f} rad (theta_ref 0.01)")
    assert abs(theta_end - 0.01) < 0.005


def test_out_of_envelope_set_point_is_refused_and_the_last_good_one_kept(unsigned_run):
    gcs = unsigned_run["gcs"]
    ack = next(s for s in gcs["steps"] if s["step"].get("speed") == 100.0)["ack"]
    assert ack["result"] == 2 and ack["result_param2"] == 1  # DENIED, out of envelope
    assert any("V_REF 100 refused" in text for text in gcs["statustext"]), gcs["statustext"]
    rows = read_csv(unsigned_run["run_dir"] / "setpoints.csv")
    # the bridge never sent 100 m/s; the flight computer refused the rogue frame itself
    refused = rows["accepted"] == 0
    assert refused.sum() == 1 and "telemetry.envelope" in str(rows["reason"][refused][0])
    assert abs(rows["V_ref"][refused][0] - unsigned_run["bus_refused"]["airspeed_ft_s"]) < 0.1
    last_good = rows["V_ref"][np.flatnonzero(rows["accepted"] == 1)[-1]]
    assert abs(last_good - TRIM_V - 5) < 0.1
    summary = unsigned_run["summary"]
    assert summary["response"]["setpoint"]["V_ft_s"] == pytest.approx(last_good)
    assert summary["telemetry"]["commands"]["refused"] >= 1
    assert summary["telemetry"]["signing"]["enabled"] is False
    assert any("unauthenticated" in text for text in gcs["statustext"])


def mavproxy(port: int, workdir: Path, commands: str) -> subprocess.Popen:
    """MAVProxy, headless, as the ground station on ``port``."""
    exe = Path(sys.executable).with_name("mavproxy.py")
    return subprocess.Popen(
        [sys.executable, str(exe), f"--master=udpin:127.0.0.1:{port}", "--daemon",
         "--non-interactive", f"--state-basedir={workdir}", f"--cmd={commands}"],
        cwd=workdir, stdin=subprocess.DEVNULL, stdout=(workdir / "mavproxy.out").open("w"),
        stderr=subprocess.STDOUT)


def stop(process: subprocess.Popen) -> None:
    """SIGTERM by PID, SIGKILL if it does not go."""
    process.terminate()
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=10)


def test_signed_bridge_with_mavproxy_rejects_unsigned_wrong_and_replayed(tmp_path):
    from pymavlink import mavutil

    port = free_udp_port()
    run_dir = tmp_path / "run"
    process, _ = start_telemetry_rig(run_dir, 24.0, port,
                                     env={"HILRIG_MAVLINK_KEY": KEY_PASSPHRASE})
    workdir = tmp_path / "mavproxy"
    workdir.mkdir()
    try:
        proxy = mavproxy(port, workdir, f"signing key {KEY_PASSPHRASE}; "
                                        f"repeat add 2 setspeed {(TRIM_V + 5) * FT:.3f}")
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and "DO_CHANGE_SPEED: ACCEPTED" not in (
                    workdir / "mavproxy.out").read_text():
                time.sleep(0.5)
            time.sleep(1.0)
        finally:
            stop(proxy)
        unsigned = ground_station(port, [{"wait": "HEARTBEAT"}, {"speed": 60.0, "timeout": 3}])
        assert unsigned["steps"][0]["found"]
        wrong = ground_station(port, [{"wait": "HEARTBEAT"}, {"speed": 60.0, "timeout": 3}],
                               key=sha256_hex("not the key"), accept_any=True)
        replay = ground_station(port, [{"wait": "HEARTBEAT"}, {"replay": 60.0}],
                                key=sha256_hex(KEY_PASSPHRASE))
    finally:
        summary = summary_at_end(process, run_dir)
    out = (workdir / "mavproxy.out").read_text()
    print(out[-1500:])
    assert "DO_CHANGE_SPEED: ACCEPTED" in out
    # MAVProxy's own telemetry log shows the live airspeed, altitude and attitude
    log = mavutil.mavlink_connection(str(workdir / "mav.tlog"))
    seen = {}
    while (message := log.recv_match(type=["VFR_HUD", "ATTITUDE"])) is not None:
        seen[message.get_type()] = message
    assert 40 < seen["VFR_HUD"].airspeed < 80 and 500 < seen["VFR_HUD"].alt < 1000
    assert abs(seen["ATTITUDE"].pitch) < 0.2
    assert unsigned["steps"][1]["ack"] is None and wrong["steps"][1]["ack"] is None
    first, second = replay["steps"][1]["acks"]
    assert first is not None and second is None
    signing = summary["telemetry"]["signing"]
    print(signing)
    assert signing["enabled"] and signing["unsigned"] >= 1 and signing["bad_signature"] >= 1
    assert signing["replayed"] >= 1 and signing["accepted"] > 0
    rows = read_csv(run_dir / "setpoints.csv")
    assert np.any((rows["accepted"] == 1) & (np.abs(rows["V_ref"] - TRIM_V - 5) < 0.1))
    assert signing["rejected"] == signing["unsigned"] + signing["bad_signature"] + signing[
        "replayed"]
    events = (run_dir / "telemetry_events.csv").read_text()
    assert "rejected" in events
