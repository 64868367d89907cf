"""The live page in a real browser during a real ``rig up --dashboard`` run.

Debian's ``chromium`` with ``chromium-driver`` under Selenium (:mod:`tests.browser_page`
installs them when missing and skips, saying why, only where they cannot be had) loads the
page of a real-time rig and checks that the charts receive data whose values are the bus's
(each row's sensor values are those of the sensor frame the dashboard received at the row's
``mono`` time, decoded from its recording ``bus_dashboard.log``, within half a count); that a
set point typed into the page is refused with its reason outside the envelope and, inside
it, reaches the flight computer (an accepted row in ``setpoints.csv``, then the set point in
force on the page); and that the page survives the rig stopping (stopped by SIGINT once
the page was checked, however long a loaded host took: the verdict in its status panel, its
charts still drawn).  Its screenshot (taken while the rig runs, after the set
point) stays in the run directory,
``runs/dashboard-browser-test/dashboard.png`` of the checkout (the CI artifact).  The browser
runs off the plant's CPUs.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from signal import SIGINT

from bus.catalog import Catalog
from bus.codec import DecodedFrame, FrameDecoder
from bus.ports import free_port
from bus.recording import read_log
from bus.runtime.os_scheduling import housekeeping_cpus
from bus.runtime.records import read_csv
from config import load_config
from scripts.run_directory import read_run_config
from tests.browser_page import (
    enter_setpoint,
    model_text,
    open_browser,
    page_rows,
    wait_for,
    wait_served,
)
from tests.rig_cli import REPO, STATUS_WAIT_S, finish, start_up
from tools.browser import pin_browser

RUN_DIR = REPO / "runs" / "dashboard-browser-test"
"""The test's run directory (kept: its screenshot is the CI artifact)."""
SENSORS = {"V": "airspeed_ft_s", "theta": "pitch_rad", "H": "altitude_ft"}
"""Page column -> signal of the ``sensors`` frame."""
COLUMNS = ("t", "mono", *SENSORS, "V_ref", "theta_ref")
"""The page's columns the test reads."""
DURATION_S = 900.0
"""The rig's duration: a bound only; the test stops it (SIGINT) once the page was checked,
however long a loaded host took to get there."""


def sensor_frames(run_dir, cfg) -> dict[float, dict]:
    """The sensor frames the dashboard received, by receive time (its bus recording)."""
    decoder = FrameDecoder(Catalog.from_config(cfg.bus))
    frames = {}
    for message in read_log(run_dir / "bus_dashboard.log"):
        frame = decoder.decode(message.arbitration_id, bytes(message.data), message.timestamp)
        if isinstance(frame, DecodedFrame) and frame.name == "sensors":
            frames[round(message.timestamp, 6)] = frame.values
    return frames


def pin_off_plant(driver) -> None:
    """The browser's processes on the CPUs the plant does not use (as the dashboard is)."""
    pin_browser(driver, housekeeping_cpus(list(load_config().rig.scheduling.plant_cpus)))


def _page_during_the_run(driver, url: str, rig) -> tuple[dict, float]:
    """The page while the rig runs: rows arrive, a refused and an accepted set point; the
    rows seen last and the set point sent."""
    started = time.monotonic()

    def step(what: str) -> None:
        print(f"[dashboard browser] {time.monotonic() - started:6.1f} s {what}", flush=True)

    wait_served(url, STATUS_WAIT_S)
    step("page served")
    pin_off_plant(driver)
    driver.set_script_timeout(60)
    driver.get(url)
    step("page loaded")
    rows = wait_for(lambda: (r := page_rows(driver, COLUMNS)) and len(r["t"]) >= 25
                    and math.isfinite(r["V_ref"][-1]) and r, STATUS_WAIT_S,
                    "the charts receive rows with the set point in force")
    step("rows with the set point in force")
    enter_setpoint(driver, 400.0, 0.0)
    refused = wait_for(lambda: "outside" in (t := model_text(driver, "setpoint_message"))
                       and t, 60, "the refusal on the page")
    assert "airspeed_ft_s 400 outside [150, 230] (telemetry.envelope)" in refused
    target = round(rows["V_ref"][-1] + 6.0, 1)
    enter_setpoint(driver, target, 0.0)
    wait_for(lambda: "sent" in model_text(driver, "setpoint_message"), 60, "sent")
    lsb = _lsb("setpoint", "airspeed_ft_s")

    def taken():
        found = read_csv(RUN_DIR / "setpoints.csv")
        return any(a == 1 and abs(v - target) <= lsb for a, v in
                   zip(found.get("accepted", ()), found.get("V_ref", ()), strict=True))

    step("set point sent")
    wait_for(taken, 60, f"V_ref {target} accepted in setpoints.csv")
    step("set point taken")
    wait_for(lambda: abs(page_rows(driver, ("V_ref",))["V_ref"][-1] - target) <= lsb, 60,
             "the new set point in force on the page")
    driver.save_screenshot(str(RUN_DIR / "dashboard.png"))
    assert rig.poll() is None, "the rig ended before the page was checked"
    return page_rows(driver, COLUMNS), target


def _lsb(frame: str, signal: str) -> float:
    cfg, _ = read_run_config(RUN_DIR)
    return Catalog.from_config(cfg.bus).signal(frame, signal).lsb


def test_the_live_page_shows_the_bus_takes_a_set_point_and_survives_the_rig():
    driver = open_browser()
    try:
        shutil.rmtree(RUN_DIR, ignore_errors=True)
        port = free_port()
        url = f"http://127.0.0.1:{port}/"
        rig = start_up(RUN_DIR, DURATION_S, "--dashboard", "--port", str(port),
                       "--free-ports", "--json")
        try:
            rows, _ = _page_during_the_run(driver, url, rig)
            rig.send_signal(SIGINT)  # as an operator ends a run (by its PID)
            out, err = finish(rig, timeout=STATUS_WAIT_S)
        finally:
            if rig.poll() is None:
                rig.kill()
                rig.communicate()
        status = model_text(driver, "status")
        after = page_rows(driver, ("t",))
    finally:
        driver.quit()
    summary = json.loads(out)
    assert summary["verdict"] in status, (status, err)  # the page saw the run's end
    assert len(after["t"]) >= 25  # still drawn after the rig and the dashboard stopped
    cfg, _ = read_run_config(RUN_DIR)
    frames = sensor_frames(RUN_DIR, cfg)
    half = {signal: _lsb("sensors", signal) / 2 for signal in SENSORS.values()}
    matched = 0
    for i, stamp in enumerate(rows["mono"]):
        frame = frames.get(round(stamp, 6))
        if frame is None:
            continue
        matched += 1
        for column, signal in SENSORS.items():
            assert abs(rows[column][i] - frame[signal]) <= half[signal], \
                (column, i, rows[column][i], frame[signal])
    assert matched >= 0.9 * len(rows["mono"]), f"{matched} of {len(rows['mono'])} rows matched"
