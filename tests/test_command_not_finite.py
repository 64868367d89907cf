"""A command that is not finite ends the run ``diverged`` on every path, with one reason.

The law holds its command for a non-finite input (``flight_computer.law``).  The offline
harness, the lockstep flight computer and the real-time one all take a sample through
``flight_computer.sampling.law_sample``, so such a command is never sent: the run ends
``diverged`` at that sample, naming it.  The nodes run as processes over a real Zenoh link;
the flight computer's law is made to hold (``tests.held_command_fc``).
"""

from __future__ import annotations

import json
import re
import subprocess

import pytest

from bus.runtime.records import read_csv
from config import load_config
from config.scenario_catalog import controller_config, load_scenario
from config.verdicts import exit_code
from flight_computer.factory import build_law
from scripts.offline.harness import simulate
from tests.held_command_fc import HeldFrom
from tests.rig_cli import _node_argv, run_node, zenoh_sets

HELD_AFTER = 10
REASON = "the control law's input or output is not finite"


def _offline_reason() -> str:
    cfg = load_config()
    scenario = load_scenario("perturbation")
    law = HeldFrom(build_law(controller_config(cfg, scenario)), HELD_AFTER)
    return simulate(cfg, scenario, duration_s=2.0, law=law).diverged


def test_offline_a_held_command_ends_the_run_at_its_sample():
    T = load_config().controller.law.sample_time_s
    assert _offline_reason().startswith(f"t = {HELD_AFTER * T:.3f} s: {REASON} (measured {{")


@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "realtime"])
def test_a_flight_computer_never_sends_a_command_that_is_not_finite(tmp_path, lockstep):
    from scripts.cli.main import main as rig_main

    design = tmp_path / "design.json"
    assert rig_main(["design", "--save", str(design), "--json"]) == 0
    run = tmp_path / "run"
    common = ("--run-dir", str(run), "--duration", "3", *(["--lockstep"] if lockstep else []),
              *zenoh_sets(), "--set", "bus.lockstep.peer_timeout_s=3")
    plant = subprocess.Popen(_node_argv("plant_sim", common), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        fc = run_node("tests.held_command_fc", *common, "--design", str(design),
                      "--held-after", str(HELD_AFTER), timeout=180)
        plant_out, plant_err = plant.communicate(timeout=120)
    finally:
        plant.kill()
        plant.wait()
    report = json.loads(fc.stdout.splitlines()[0])
    assert report["verdict"] == "diverged", (report, fc.stderr)
    assert fc.returncode == exit_code("diverged")
    T = load_config().controller.law.sample_time_s
    held_at = round(float(re.match(r"t=([0-9.]+) s: ", report["reason"])[1]) / T)
    assert REASON in report["reason"]
    rows = read_csv(run / "fc.csv")
    # no row (and so no controls frame) for the held sample or after it
    assert rows["k"].max() < held_at
    if lockstep:  # the harness's samples bit for bit: the same sample, the same reason
        assert held_at == HELD_AFTER and len(rows["k"]) == HELD_AFTER
        assert report["reason"] == _offline_reason().replace("t = ", "t=", 1)
    else:  # the plant got no controls frame after the last row's
        received = read_csv(run / "controls_rx.csv")
        assert len(received["counter"]) <= len(rows["k"])
    assert json.loads(plant_out.splitlines()[0])["verdict"] != "completed", plant_err
