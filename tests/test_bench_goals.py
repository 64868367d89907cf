"""rig bench: the goals of every benchmark and whether they were met, from its own JSON."""

from __future__ import annotations

from scripts.cli.cmd_bench import goals_met


def test_goals_from_met_mapping_and_suffixed_keys():
    figures = {"met": {"T0.01": False, "T0.05": None}, "law_step_meets_goal": True,
               "rig_roundtrip_over_raw_zenoh_met": False, "law_step_goal_s": 1e-5,
               "verdict_met": "yes"}  # not a bool: not a goal flag
    assert goals_met(figures) == {"T0.01": False, "T0.05": None, "law_step": True,
                                  "rig_roundtrip_over_raw_zenoh": False}


def test_benchmark_without_goals():
    assert goals_met({"benchmark": "sweep", "elapsed_s": 2.9}) == {}
