"""Operating envelope (section 3.3.5): point construction, criteria, boundaries, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from config import load_config
from config.errors import ConfigError
from scripts.cli.main import main
from scripts.offline import envelope as env


def test_defaults_validate_and_yaml_matches_schema(cfg):
    from config.envelope_schema import EnvelopeConfig

    assert EnvelopeConfig().criteria.max_saturation_s == cfg.envelope.criteria.max_saturation_s
    assert set(cfg.envelope.axes) == {"V", "theta_ref", "dist_V", "dist_theta", "Xcg", "rho"}


def test_bad_axis_range_is_refused_with_its_name():
    with pytest.raises(ConfigError, match="envelope"):
        load_config(overrides=["envelope.axes.V.start=300"])


def test_point_scenarios(cfg):
    shifted = env.point_scenario(cfg, {"Xcg": -1.0})
    assert shifted.plant_overrides == ["aircraft.Xcg=-1.0"] and shifted.initial_offset.V == 15.0
    level = env.point_scenario(cfg, {"V": 170.0})
    assert level.equilibrium.V == 170.0
    disturbed = env.point_scenario(cfg, {"dist_theta": 0.2})
    assert disturbed.disturbance.theta == 0.2 and disturbed.initial_offset.V == 0.0
    assert env.point_scenario(cfg, {"theta_ref": 0.05}).setpoint_offset.theta == 0.05


def test_swings_count_sustained_oscillation_only():
    t = np.linspace(0, 10, 201)
    assert env.swings(0.05 * np.sin(2 * np.pi * t), 0.005, 0.4) >= 6
    assert env.swings(0.05 * np.exp(-3 * t) * np.sin(2 * np.pi * t), 0.005, 0.4) == 0


def test_nominal_point_is_ok_and_a_forward_cg_is_not(cfg):
    nominal = env.evaluate((cfg, {"Xcg": 0.2}, "single", 8.0))
    assert nominal["class"] == "ok", nominal
    assert nominal["spectral_radius"] < 1.0
    forward = env.evaluate((cfg, {"Xcg": 1.0}, "single", 8.0))
    assert forward["class"] in {"unstable", "oscillatory"}, forward


def test_untrimmable_airspeed_is_classified(cfg):
    assert env.evaluate((cfg, {"V": 300.0}, "single", 2.0))["class"] == "untrimmed"


def test_boundaries_are_the_ok_run_around_nominal(cfg):
    classes = ["saturated", "ok", "ok", "ok", "oscillatory"]
    rows = [
        {"point": {"rho": v}, "class": c, "flags": [] if c == "ok" else [c]}
        for v, c in zip([0.002, 0.004, 0.005, 0.006, 0.008], classes, strict=True)
    ]
    bound = env.boundaries(cfg, "rho", rows)
    assert (bound["low"], bound["high"]) == (0.004, 0.006)
    assert (bound["low_limit"], bound["high_limit"]) == ("saturated", "oscillatory")


def test_cli_sweep_writes_table_json_and_png(tmp_path, capsys):
    code = main(
        [
            "envelope",
            "--axes",
            "rho",
            "--points",
            "3",
            "--duration",
            "3",
            "--run-dir",
            str(tmp_path),
            "--json",
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    rows = report["sweep"]["single"]["rho"]["rows"]
    assert [r["point"]["rho"] for r in rows] == [0.002, 0.007, 0.012]
    assert (tmp_path / "envelope.json").is_file() and (tmp_path / "envelope.png").is_file()


def test_cli_grid(tmp_path, capsys):
    code = main(
        [
            "envelope",
            "--grid",
            "V,Xcg",
            "--points",
            "2",
            "--duration",
            "2",
            "--workers",
            "1",
            "--run-dir",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "V / Xcg" in out and (tmp_path / "envelope.png").is_file()


def test_a_signal_once_the_points_are_done_waits_until_the_files_are_written(
        tmp_path, monkeypatch, capsys):
    """A stop signal that comes after the last point, while the run directory is written,
    lost it: ``envelope.json`` was never written (the rig exited 3 with nothing on disk)."""
    import os
    import signal

    from scripts.offline import envelope_report

    real_write_config = envelope_report.write_config

    def signalled_write_config(directory, cfg):
        os.kill(os.getpid(), signal.SIGHUP)  # delivered here, in the main thread
        real_write_config(directory, cfg)

    monkeypatch.setattr(envelope_report, "write_config", signalled_write_config)
    code = main(["envelope", "--axes", "rho", "--points", "2", "--duration", "2",
                 "--workers", "1", "--run-dir", str(tmp_path), "--json"])
    assert code == 0  # every point ran: the work was done when the signal came
    report = json.loads((tmp_path / "envelope.json").read_text())
    assert report["interrupted"] is False
    assert all(r["class"] != env.NOT_RUN for r in report["sweep"]["single"]["rho"]["rows"])
    assert (tmp_path / "envelope.csv").is_file() and (tmp_path / "envelope.png").is_file()
    assert json.loads(capsys.readouterr().out) == report


def test_a_signal_while_the_boundaries_are_found_waits_too(tmp_path, monkeypatch):
    """After the last point, before the run directory: the boundaries of the points that ran
    are computed, and a signal then ended the command with exit 3 and no ``envelope.json``."""
    import os
    import signal

    real_boundaries = env.boundaries

    def signalled_boundaries(cfg, axis, rows):
        os.kill(os.getpid(), signal.SIGTERM)
        return real_boundaries(cfg, axis, rows)

    monkeypatch.setattr(env, "boundaries", signalled_boundaries)
    code = main(["envelope", "--axes", "rho", "--points", "2", "--duration", "2",
                 "--workers", "1", "--run-dir", str(tmp_path), "--json"])
    report = json.loads((tmp_path / "envelope.json").read_text())
    assert code == 0 and report["interrupted"] is False
    assert all(r["class"] != env.NOT_RUN for r in report["sweep"]["single"]["rho"]["rows"])
