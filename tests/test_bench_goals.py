"""rig bench: the goals of every benchmark and whether they were met, from its own JSON."""

from __future__ import annotations

from scripts.cli.cmd_bench import goals_met, steal_s


def test_goals_from_met_mapping_and_suffixed_keys():
    figures = {"met": {"T0.01": False, "T0.05": None}, "law_step_meets_goal": True,
               "rig_roundtrip_over_raw_zenoh_met": False, "law_step_goal_s": 1e-5,
               "verdict_met": "yes"}  # not a bool: not a goal flag
    assert goals_met(figures) == {"T0.01": False, "T0.05": None, "law_step": True,
                                  "rig_roundtrip_over_raw_zenoh": False}


def test_benchmark_without_goals():
    assert goals_met({"benchmark": "sweep", "elapsed_s": 2.9}) == {}


def test_steal_time_is_the_eighth_field_of_the_cpu_line():
    stat = "cpu  78227 0 11031 252639 607 0 886 828 0 0\ncpu0 1 2 3 4 5 6 7 8 0 0\n"
    assert steal_s(stat) == 8.28
    assert steal_s("intr 1 2 3\n") is None and steal_s("cpu 1 2\n") is None


def _round(index: int, added_pp: float) -> dict:
    from bench.bench_dashboard import one_round

    share = {"dashboard": 0.2, "browser": 0.5, "rig_up": 0.02}
    return one_round(index, {"overrun_fraction": 0.001},
                     {"overrun_fraction": 0.001 + added_pp / 100, "cpu_share": share,
                      "updates_per_s": 10.0 - index})


def test_the_dashboard_bench_names_its_goal_met_or_not():
    from bench.bench_dashboard import GOAL, UPDATES_GOAL, judge

    met = judge([_round(0, 0.03), _round(1, -0.17)], windows=2, window_s=20.0)
    assert goals_met(met) == {GOAL: True, UPDATES_GOAL: False}  # 9 updates/s in round 1
    assert abs(met["worst_added_overrun_pp"] - 0.03) < 1e-9
    assert met["page_updates_per_s_min"] == 9.0  # the slowest round's page
    missed = judge([_round(0, 0.03), _round(1, 0.925)], windows=2, window_s=20.0)
    assert goals_met(missed) == {GOAL: False, UPDATES_GOAL: False}
    fast = judge([_round(0, 0.03)], windows=1, window_s=20.0)  # 10 updates/s: the goal
    assert goals_met(fast) == {GOAL: True, UPDATES_GOAL: True}


def test_every_committed_result_gives_its_goals():
    import json
    from pathlib import Path

    for path in sorted((Path(__file__).resolve().parents[1] / "bench" / "results").glob("*.json")):
        goals = goals_met(json.loads(path.read_text()))
        assert all(isinstance(ok, bool | None) for ok in goals.values()), path.name
