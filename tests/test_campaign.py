"""``rig campaign``: plans, resumability, a real Dask cluster, Sobol indices, the thesis link."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from config.errors import ConfigError
from config.scenario_catalog import load_scenario
from flight_computer.sensitivity import trajectory_sensitivity
from scripts.campaign.campaign import (
    TABLE_FILE,
    CampaignContext,
    run_campaign,
    run_one,
)
from scripts.campaign.campaign_directory import ResultStore
from scripts.campaign.campaign_plan import build_plan, load_campaign, resolve_campaign_path
from scripts.campaign.campaign_results import sobol_indices
from scripts.campaign.campaign_table import read_table
from tests.rig_cli import REPO, run_rig, start_rig
from tools.dask_processes import dask_processes

#: Dispersions of the resume / cluster campaign: a plant parameter, sensor noise (seeded per
#: run) and a converter setting (rounded), so every kind of override crosses process borders.
MIXED = {
    "aircraft.Xcg": {"distribution": "normal", "mean": 0.2, "std": 0.1},
    "sensor_noise.pitch_rad": {"distribution": "uniform", "low": 0.0, "high": 0.0003},
    "bus.converter_bits": {"distribution": "uniform", "low": 10.5, "high": 14.5},
}
MIXED_RUNS = 24
#: |campaign p dtheta/dp - rig sensitivity| / |rig sensitivity| at 1.2 s (docs/guide/campaigns.md).
THESIS_LINK_TOLERANCE = 0.02


def write_campaign(directory: Path, name: str, **body) -> Path:
    path = Path(directory) / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"campaign": body}, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def mixed_file(tmp_path_factory) -> Path:
    return write_campaign(
        tmp_path_factory.mktemp("campaign"), "mixed", scenario="perturbation", duration_s=4.0,
        sampling="random", runs=MIXED_RUNS, seed=11, dispersions=MIXED,
    )  # fmt: skip


@pytest.fixture(scope="module")
def local_reference(mixed_file, tmp_path_factory) -> str:
    """The mixed campaign run uninterrupted on the default local cluster: its table's text."""
    directory = tmp_path_factory.mktemp("local")
    result = run_campaign(mixed_file, run_dir=directory, progress=False)
    assert result["execution"]["executed_runs"] == MIXED_RUNS
    return (directory / TABLE_FILE).read_text()


@pytest.fixture(scope="module")
def dask_cluster():
    """A real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 (free port)."""
    from distributed import Client

    with dask_processes(workers=2) as address:
        with Client(address, timeout="30s") as client:
            assert len(client.scheduler_info()["workers"]) == 2
        yield address


# ----------------------------------------------------------------------------- plans


@pytest.mark.parametrize("sampling", ["random", "lhs", "sobol", "saltelli"])
def test_plan_is_deterministic(mixed_file, tmp_path, sampling):
    spec = load_campaign(mixed_file).model_copy(update={"sampling": sampling, "runs": 16})
    first = build_plan(spec, 0.001)
    again = build_plan(spec, 0.001)
    other = build_plan(spec, 0.001, seed=12)
    np.testing.assert_array_equal(first.values, again.values)
    assert not np.array_equal(first.values, other.values)
    assert first.runs == (16 * (3 + 2) if sampling == "saltelli" else 16)
    bits = first.values[:, first.names.index("bus.converter_bits")]
    assert set(np.unique(bits)) <= {11.0, 12.0, 13.0, 14.0}  # whole bits


def test_latin_hypercube_has_one_point_per_stratum(mixed_file):
    spec = load_campaign(mixed_file).model_copy(update={"sampling": "lhs", "runs": 25})
    plan = build_plan(spec, 0.001)
    for j in range(plan.unit.shape[1]):
        assert sorted(np.floor(plan.unit[:, j] * 25).astype(int)) == list(range(25))


def test_sample_times_are_rounded_to_the_plant_step_and_said_so(tmp_path):
    path = write_campaign(
        tmp_path,
        "t",
        runs=50,
        dispersions={
            "controller.law.sample_time_s": {"distribution": "uniform", "low": 0.02, "high": 0.09}
        },
    )
    plan = build_plan(load_campaign(path), 0.001)
    steps = plan.values[:, 0] / 0.001
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert any("plant_step_s = 0.001 s" in note for note in plan.notes)


@pytest.mark.parametrize(
    ("name", "dispersion", "expected"),
    [
        ("aircraft.Xcgg", {"distribution": "uniform", "low": 0, "high": 1},
         ["campaign.dispersions.aircraft.Xcgg", "unknown quantity", "aircraft.<Cl0|", "Xcg"]),
        ("aircraft.Xcg", {"distribution": "gauss", "mean": 0.2, "std": 0.1},
         ["campaign.dispersions.aircraft.Xcg.distribution", "'uniform', 'normal'"]),
        ("aircraft.Xcg", {"distribution": "normal", "mean": 0.2},
         ["aircraft.Xcg", "takes mean, std; missing std"]),
        ("sensor_noise.pitch_rad", {"distribution": "normal", "mean": 0.0, "std": 0.001},
         ["sensor_noise.pitch_rad", "outside the allowed [0.0, inf]", "truncnormal"]),
        ("aircraft.rho", {"distribution": "uniform", "low": 0.005, "high": 0.004},
         ["aircraft.rho", "low < high"]),
    ],
)  # fmt: skip
def test_bad_campaign_files_are_refused_naming_file_and_field(tmp_path, name, dispersion,
                                                              expected):  # fmt: skip
    path = write_campaign(tmp_path, "bad", dispersions={name: dispersion})
    with pytest.raises(ConfigError) as info:
        load_campaign(path)
    message = str(info.value)
    assert str(path) in message
    for text in expected:
        assert text in message, message


def test_unknown_keys_scenarios_and_loop_conflicts_are_refused(tmp_path):
    xcg = {"aircraft.Xcg": {"distribution": "uniform", "low": 0.1, "high": 0.3}}
    path = write_campaign(tmp_path, "typo", sampling="latin", dispersions=xcg)
    with pytest.raises(ConfigError, match=r"campaign\.sampling.*'random', 'lhs', 'sobol'"):
        load_campaign(path)
    path = write_campaign(tmp_path, "scenario", scenario="nope", dispersions=xcg)
    with pytest.raises(ConfigError, match=r"scenario\.yaml.*campaign\.scenario.*unknown scenario"):
        run_campaign(path, run_dir=tmp_path / "x", progress=False)
    path = write_campaign(
        tmp_path,
        "cont",
        loop="continuous",
        dispersions={"bus.converter_bits": {"distribution": "uniform", "low": 8, "high": 12}},
    )
    with pytest.raises(ConfigError, match=r"bus\.converter_bits: the continuous loop has no"):
        run_campaign(path, run_dir=tmp_path / "y", progress=False)
    with pytest.raises(ConfigError, match="examples in config/campaigns: .*thesis_xcg"):
        resolve_campaign_path("no_such_campaign")


def test_a_campaign_file_is_read_as_the_config_is(tmp_path):
    """Through ``config.yaml_io``: a key given twice is refused naming both lines (PyYAML kept
    the last one), and ``1e-1`` is a number (PyYAML's YAML 1.1 read it as a string)."""
    path = tmp_path / "twice.yaml"
    path.write_text("campaign:\n  runs: 4\n  runs: 8\n")
    with pytest.raises(ConfigError, match=r"twice\.yaml, line 3: duplicate key 'runs' \(first "
                                          r"given at line 2\)"):
        load_campaign(path)
    path = tmp_path / "exponents.yaml"
    path.write_text("campaign:\n  runs: 4\n  dispersions:\n    aircraft.Xcg: "
                    "{distribution: uniform, low: 1e-1, high: 3e-1}\n")
    assert load_campaign(path).dispersions["aircraft.Xcg"].support() == (0.1, 0.3)


def test_example_campaigns_load():
    names = sorted(p.stem for p in (REPO / "config" / "campaigns").glob("*.yaml"))
    assert names == ["saltelli_xcg_rho_cla", "sample_time_lhs", "thesis_xcg", "xcg_rho_noise"]
    for name in names:
        spec = load_campaign(resolve_campaign_path(name))
        assert build_plan(spec, 0.001).runs >= spec.runs


# ----------------------------------------------------------------------------- execution


def test_cluster_table_equals_local_table(mixed_file, local_reference, dask_cluster, tmp_path):
    result = run_campaign(mixed_file, run_dir=tmp_path, scheduler=dask_cluster, progress=False)
    assert result["execution"]["scheduler"] == dask_cluster
    table = (tmp_path / TABLE_FILE).read_text()
    rows = read_table(tmp_path / TABLE_FILE)
    assert len(rows) == MIXED_RUNS
    assert len({row["noise_seed"] for row in rows}) == MIXED_RUNS
    assert len({row["verdict"] for row in rows}) >= 1
    assert table == local_reference


def test_interrupted_campaign_resumes_and_equals_an_uninterrupted_run(
    mixed_file, local_reference, tmp_path
):
    campaign = ("campaign", str(mixed_file), "--run-dir", str(tmp_path))
    process = start_rig(*campaign, "--workers", "1", "--no-progress", text=False,
                        stdout=subprocess.DEVNULL, start_new_session=True)
    results = tmp_path / "results.jsonl"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if results.exists() and results.read_text().count("\n") >= 3:
                break
            time.sleep(0.02)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)  # the rig and its local cluster's workers
        process.wait()
    assert process.returncode == -signal.SIGKILL, process.stderr.read().decode()[-2000:]
    finished = len(ResultStore(tmp_path).load())
    print(f"interrupted after {finished} of {MIXED_RUNS} runs")
    assert 3 <= finished < MIXED_RUNS
    assert not (tmp_path / TABLE_FILE).exists()
    again = run_rig(*campaign, "--json", check=False, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    summary = json.loads(again.stdout)
    assert summary["execution"]["resumed_runs"] == finished
    assert summary["execution"]["executed_runs"] == MIXED_RUNS - finished
    lines = results.read_text().splitlines()
    assert sorted(json.loads(line)["run"] for line in lines) == list(range(MIXED_RUNS))
    assert (tmp_path / TABLE_FILE).read_text() == local_reference


def test_a_directory_is_never_resumed_with_another_plan(mixed_file, tmp_path):
    (tmp_path / "campaign.json").write_text(json.dumps({"fingerprint": "another"}))
    with pytest.raises(ConfigError, match="holds results of another campaign"):
        run_campaign(mixed_file, run_dir=tmp_path, progress=False)


# ----------------------------------------------------------------------------- Sobol


def test_sobol_pipeline_recovers_analytic_indices(tmp_path):
    """y = 4 u0 + u1 on the unit square: S1 = ST = 16/17 and 1/17 (uniform inputs)."""
    path = write_campaign(
        tmp_path,
        "s",
        sampling="saltelli",
        runs=1024,
        dispersions={
            "aircraft.Xcg": {"distribution": "uniform", "low": 0.0, "high": 1.0},
            "aircraft.rho": {"distribution": "uniform", "low": 0.0, "high": 1.0},
        },
    )
    plan = build_plan(load_campaign(path), 0.001)
    rows = [{"y": 4 * a + b} for a, b in plan.values]
    indices = sobol_indices(rows, plan, ["y"])["y"]
    for name, exact in (("aircraft.Xcg", 16 / 17), ("aircraft.rho", 1 / 17)):
        for key in ("S1", "ST"):
            assert abs(indices[name][key] - exact) <= max(3 * indices[name][f"{key}_conf"], 0.02)


def test_saltelli_campaign_gives_sobol_indices_with_intervals(dask_cluster, tmp_path):
    path = write_campaign(tmp_path, "saltelli", scenario="probe", duration_s=2.0,
                          sampling="saltelli", runs=16, seed=5, dispersions={
        "aircraft.Xcg": {"distribution": "uniform", "low": -0.3, "high": 0.7},
        "aircraft.rho": {"distribution": "uniform", "low": 0.0048, "high": 0.00488}},
        figures=["theta_dev_at_1.2_s", "peak_elevator"])  # fmt: skip
    result = run_campaign(path, run_dir=tmp_path / "run", scheduler=dask_cluster, progress=False)
    assert result["runs"] == 16 * (2 + 2)
    sobol = result["sobol"]["theta_dev_at_1.2_s"]
    print(json.dumps(sobol, indent=1))
    for entry in sobol.values():
        assert entry["S1_conf"] > 0 and entry["ST_conf"] > 0
    # Xcg spans 1 ft, rho +-1 %: theta(1.2 s) is Xcg's doing.
    assert sobol["aircraft.Xcg"]["ST"] > 0.9 and sobol["aircraft.Xcg"]["S1"] > 0.5
    assert sobol["aircraft.rho"]["ST"] < 0.01
    assert abs(sobol["aircraft.rho"]["S1"]) < 0.01
    assert (tmp_path / "run" / "sobol.png").stat().st_size > 0


# ----------------------------------------------------------------------------- thesis link


def test_thesis_link_campaign_slope_matches_local_sensitivity(dask_cluster, tmp_path, cfg):
    """Continuous controller, probe scenario, Xcg +-2 %: slope of theta(1.2 s) = p dtheta/dp."""
    local = trajectory_sensitivity(cfg, load_scenario("probe"), "Xcg", duration_s=1.5)
    expected = float(local.at(1.2)[2])
    result = run_campaign("thesis_xcg", run_dir=tmp_path / "c", scheduler=dask_cluster,
                          progress=False)  # fmt: skip
    fit = result["slopes"]["aircraft.Xcg"]["theta_dev_at_1.2_s"]
    sampled = run_campaign("thesis_xcg", run_dir=tmp_path / "s", scheduler=dask_cluster,
                           progress=False, loop="sampled")  # fmt: skip
    sampled_fit = sampled["slopes"]["aircraft.Xcg"]["theta_dev_at_1.2_s"]
    print(f"p dtheta/dXcg at 1.2 s: rig sensitivity {expected:.5f}, campaign continuous "
          f"{fit['normalized']:.5f} ± {fit['normalized_stderr']:.1e}, sampled (T = 0.05 s) "
          f"{sampled_fit['normalized']:.5f}")  # fmt: skip
    assert abs(fit["normalized"] - expected) <= THESIS_LINK_TOLERANCE * abs(expected)
    assert fit["normalized_stderr"] < 0.2 * THESIS_LINK_TOLERANCE * abs(expected)
    # Comparing unlike forms fails the same tolerance: the T = 0.05 s sampled loop is another
    # system (its sensitivity tends to the continuous one as T -> 0, docs/guide/campaigns.md).
    assert abs(sampled_fit["normalized"] - expected) > 5 * THESIS_LINK_TOLERANCE * abs(expected)


def test_a_run_the_config_refuses_is_failed_with_its_reason(cfg):
    context = CampaignContext(cfg, load_scenario("probe"), 1.0, "sampled", True, (1.2,), 0)
    row = run_one(context, 3, ("controller.law.computation_delay_s",), (0.06,))
    assert row["verdict"] == "failed"
    assert "computation_delay_s" in row["reason"] and "must be < sample_time_s" in row["reason"]
    assert np.isnan(row["theta_dev_at_1.2_s"]) and np.isnan(row["settling_time_s"])
