"""The flight computer at run time knows the aircraft only through the bus.

Its process (``python -m flight_computer``) never imports ``plant_sim`` (nor the design
modules that linearize it; ``tests/test_layers.py`` checks the imports): it runs a stored
design (``rig design --save``), which must give exactly the law
``flight_computer.factory.build_law`` makes.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from config import load_config
from config.errors import ConfigError
from config.scenario_catalog import controller_config, load_scenario
from flight_computer.signals import Measurement, Setpoint
from tests.rig_cli import run_node


def _run(*args: str, timeout: float = 120, env: dict | None = None
         ) -> subprocess.CompletedProcess:
    """``python -m flight_computer ARGS`` (that it never imports the plant model is
    ``tests/test_layers.py``'s)."""
    return run_node("flight_computer", *args, timeout=timeout, env=env)


def _imported(stderr: str) -> set[str]:
    """The modules a process loaded, from its ``PYTHONPROFILEIMPORTTIME`` lines on stderr."""
    return {line.rpartition("|")[2].strip() for line in stderr.splitlines()
            if line.startswith("import time:")}


def test_node_runs_a_stored_design_to_its_end(tmp_path):
    """Build the node from a stored design and run it to its end (no plant there: it gives
    up after the start timeout)."""
    design = tmp_path / "design.json"
    from scripts.cli.main import main as rig_main

    assert rig_main(["design", "--save", str(design), "--json"]) == 0
    result = _run("--run-dir", str(tmp_path / "run"), "--design", str(design), "--duration",
                  "1", "--set", "rig.start_timeout_s=0.3",
                  "--set", 'bus.zenoh.connect=["tcp/127.0.0.1:9"]')
    # a node that gave up exits with its verdict's code (config.verdicts), as rig up would
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout.splitlines()[0])
    assert report["verdict"] == "aborted" and "no sensor frames" in report["reason"]


def test_the_node_runs_its_design_without_loading_python_control(tmp_path):
    """python-control designs; the node only runs what was designed, so its process never
    loads it (under emulation, or on a loaded host, that import alone took minutes)."""
    design = tmp_path / "design.json"
    from scripts.cli.main import main as rig_main

    assert rig_main(["design", "--save", str(design), "--json"]) == 0
    result = _run("--run-dir", str(tmp_path / "run"), "--design", str(design), "--duration",
                  "1", "--set", "rig.start_timeout_s=0.3",
                  "--set", 'bus.zenoh.connect=["tcp/127.0.0.1:9"]',
                  env={"PYTHONPROFILEIMPORTTIME": "1"})
    loaded = _imported(result.stderr)
    assert {"flight_computer.node", "flight_computer.design_store"} <= loaded, result.stderr[-2000:]
    assert "control" not in loaded and not any(m.startswith("control.") for m in loaded)


def test_node_without_a_design_tells_the_operator_what_to_run(tmp_path):
    result = _run("--run-dir", str(tmp_path / "run"))
    assert result.returncode == 2, result.stderr
    assert "rig design --save design.json" in result.stderr
    assert "--design" in result.stderr


def test_stored_design_gives_the_same_law_bit_for_bit(tmp_path):
    from flight_computer.design_store import law_from_document, read_design, save_design
    from flight_computer.factory import build_law
    from flight_computer.lqr_design import design_controller

    cfg = load_config(overrides=["controller.design=discrete",
                                 "controller.law.sample_time_s=0.04"])
    scenario = load_scenario("perturbation")
    ctrl = controller_config(cfg, scenario)
    save_design(tmp_path / "d.json", ctrl, design_controller(ctrl), scenario.name)
    stored = law_from_document(read_design(tmp_path / "d.json"), ctrl)
    fresh = build_law(ctrl)
    for name, gain in fresh.gains().items():
        np.testing.assert_array_equal(stored.gains()[name], gain, err_msg=name)
    np.testing.assert_array_equal(stored.design.trim_x, fresh.design.trim_x)
    setpoint = Setpoint(V_ref=float(fresh.design.trim_x[1]),
                        theta_ref=float(fresh.design.trim_x[2]))
    for k in range(20):
        m = Measurement(V=190.0 + 0.5 * k, theta=0.01 * np.sin(k), H=2000.0 - k)
        a, b = stored.step(m, setpoint), fresh.step(m, setpoint)
        assert (a.elevator_rad, a.flap_rad, a.throttle) == (b.elevator_rad, b.flap_rad,
                                                              b.throttle)


def test_a_design_for_other_settings_is_refused_with_the_keys(tmp_path, cfg):
    from flight_computer.design_store import law_from_document, read_design, save_design
    from flight_computer.lqr_design import design_controller

    scenario = load_scenario("perturbation")
    ctrl = controller_config(cfg, scenario)
    save_design(tmp_path / "d.json", ctrl, design_controller(ctrl))
    other = controller_config(load_config(overrides=["controller.law.sample_time_s=0.02",
                                                     "aircraft.Cla=4.7"]), scenario)
    with pytest.raises(ConfigError) as info:
        law_from_document(read_design(tmp_path / "d.json"), other, "d.json")
    message = str(info.value)
    assert "controller.law.sample_time_s" in message and "aircraft.Cla" in message
    assert "rig design --save" in message
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(ConfigError, match="rig design --save"):
        read_design(tmp_path / "bad.json")
