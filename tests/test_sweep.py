"""The sample-time sweep: measured critical T against ``rig predict``'s."""

from __future__ import annotations

import json

import pytest

from config import load_config
from config.scenario_catalog import load_scenario
from scripts.offline.sweep import classify, measure_point, sweep
from tests.rig_cli import LOADED_HOST_SETS, run_rig


def test_short_sweep_finds_the_predicted_boundary_within_5_ms(cfg):
    result = sweep(cfg, load_scenario("probe"), [0.07, 0.08, 0.09], 20.0,
                   workers=2, progress=False)
    assert result["critical_T_predicted"] == pytest.approx(0.0772, abs=0.001)
    assert result["critical_T_measured"] is not None
    assert abs(result["critical_T_measured"] - result["critical_T_predicted"]) < 0.005
    low, high = result["bracket"]
    assert high - low <= 0.004
    verdicts = {row["T"]: row["verdict"] for row in result["rows"]}
    assert verdicts[0.07] == "stable" and verdicts[0.09] == "unstable"


def test_full_state_loop_has_no_boundary_in_the_range():
    cfg = load_config(overrides=["controller.law.measurement=full_state"])
    point = measure_point(cfg, load_scenario("probe"), 0.12, 15.0)
    assert point.verdict == "stable" and point.predicted_growth_rate < 0


def test_unstable_point_grows_at_about_the_predicted_rate(cfg):
    point = measure_point(cfg, load_scenario("probe"), 0.09, 15.0)
    assert point.verdict == "unstable"
    assert point.growth_rate > 0.5 and point.predicted_growth_rate > 0.5
    assert 2.5 < point.predicted_frequency_hz < 4.0


def test_classification_thresholds():
    assert classify(0.2, 0.01) == "unstable"
    assert classify(-0.2, 0.01) == "stable"
    assert classify(0.005, 0.01) == "marginal"
    assert classify(None, 0.01) == "marginal"


def test_rig_sweep_json_contract(tmp_path):
    out = json.loads(run_rig("sweep", "--from", "0.06", "--to", "0.09", "--step", "0.03",
                             "--duration", "10", "--json", "--run-dir", str(tmp_path)).stdout)
    assert set(out) >= {"critical_T_measured", "critical_T_predicted", "configuration", "rows"}
    assert all({"T", "growth_rate", "verdict"} <= set(row) for row in out["rows"])
    for artefact in ("sweep.csv", "sweep.png", "sweep.json", "config.json"):
        assert (tmp_path / artefact).stat().st_size > 0


def _zenoh_ports() -> tuple[str, ...]:
    from bus.ports import free_port

    endpoint = f'["tcp/127.0.0.1:{free_port()}"]'
    return (f"bus.zenoh.listen={endpoint}", f"bus.zenoh.connect={endpoint}", *LOADED_HOST_SETS)


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "realtime"])
def test_two_process_sweep_points_agree_with_the_in_process_verdicts(tmp_path, realtime):
    from scripts.rig.sweep_bus import BusRunner

    overrides = _zenoh_ports()
    cfg = load_config(overrides=list(overrides))
    runner = BusRunner(None, overrides, "zenoh", realtime, str(tmp_path))
    for period, expected in ((0.07, "stable"), (0.09, "unstable")):
        offline = measure_point(cfg, load_scenario("probe"), period, 10.0)
        over_bus = measure_point(cfg, load_scenario("probe"), period, 10.0, runner=runner)
        assert offline.verdict == expected
        assert over_bus.verdict == offline.verdict, (period, over_bus, offline)
        if not realtime:  # lockstep over the bus is bit-identical to the in-process harness
            assert over_bus.growth_rate == offline.growth_rate


def test_a_stop_signal_after_the_last_point_waits_for_the_sweep_to_be_written(
        tmp_path, monkeypatch, capsys):
    """A real SIGTERM that arrives once every point has run (here while the prediction is
    computed, as it did on a fast host) is held: the sweep is written whole, not lost, and
    the command says the signal came too late to stop anything (it ended with exit 3 and no
    ``sweep.json``)."""
    import os
    import signal

    import scripts.offline.sweep as engine
    from scripts.cli.main import main

    predict = engine.predict_critical_T

    def signalled_meanwhile(cfg):
        os.kill(os.getpid(), signal.SIGTERM)
        return predict(cfg)

    monkeypatch.setattr(engine, "predict_critical_T", signalled_meanwhile)
    code = main(["sweep", "--from", "0.06", "--to", "0.09", "--step", "0.03", "--duration",
                 "5", "--workers", "1", "--no-progress", "--run-dir", str(tmp_path)])
    written = json.loads((tmp_path / "sweep.json").read_text())
    assert code == 0 and written["interrupted"] is None
    assert {0.06, 0.09} <= {row["T"] for row in written["rows"]}  # and the bisection's
    assert written["bracket"] is not None and written["critical_T_predicted"] is not None
    assert "SIGTERM came after the last point" in capsys.readouterr().err
