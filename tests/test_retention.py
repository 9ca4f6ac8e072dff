"""Forgetting and the exploration around the goals (agent.learner.retention), by hand on a
small constructed run, in a run's summary and in the report."""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.retention import forgetting, forgetting_pairs, goal_density, last_chosen

# 2 goals, 140 iterations: goal 0 chosen at iterations 0-9 only, goal 1 at 10-139
IT_GOAL = np.array([0] * 10 + [1] * 130)
EVAL_ITERATION = np.array([0, 10, 20, 30, 140])
ERRORS = np.array([[100.0, 100.0], [50.0, 90.0], [60.0, 80.0], [70.0, 70.0], [90.0, 60.0]])


def test_last_chosen_is_the_last_iteration_before_each_evaluation():
    assert last_chosen(IT_GOAL, 2, EVAL_ITERATION).tolist() == [[-1, -1], [9, -1], [9, 19], [9, 29], [9, 139]]


def test_forgetting_compares_with_the_first_evaluation_after_the_last_choice():
    # goal 0 last chosen at 9: the evaluation at 10 is its reference (50 mm); at 20, 30 and
    # 140 it is 10, 20 and 130 iterations old and 10, 20 and 40 mm worse; goal 1 is chosen
    # before every evaluation, so it has no pair
    ages, changes = forgetting_pairs(ERRORS, EVAL_ITERATION, IT_GOAL)
    assert ages.tolist() == [10, 20, 130] and changes.tolist() == [10.0, 20.0, 40.0]
    summary = forgetting(ERRORS, EVAL_ITERATION, IT_GOAL)
    assert summary["age"] == 100 and summary["pairs"] == 1 and summary["mean_change"] == 40.0
    bins = {b["age_from"]: b for b in summary["by_age"]}
    assert bins[0]["pairs"] == 2 and bins[0]["mean_change"] == 15.0
    assert bins[100]["pairs"] == 1 and bins[100]["mean_change"] == 40.0 and bins[25]["mean_change"] is None
    assert bins[800]["age_to"] is None


def test_goal_density_is_the_share_near_the_goals_over_the_uniform_share():
    commands = np.array([[50.0, 50.0]] * 5 + [[0.0, 0.0]] * 5)  # 10 commands: 5 at the goal, 5 in a corner
    density = goal_density(commands, np.array([[50.0, 50.0]]), 0.0, 100.0)
    assert density["uniform_share"] == pytest.approx(np.pi * 50**2 / 100**2, rel=0.01)
    expected = np.array([1.0, 1.0, 0.5, 0.0, 0.0]) / density["uniform_share"]
    np.testing.assert_allclose(density["by_window"], expected)


def test_the_report_prints_forgetting_and_goal_density_per_configuration(tmp_path):
    from test_report import synthetic_sweep

    from agent.results.report import write_report
    from agent.results.run_metrics import forgetting_mm, goal_density_late
    from agent.runs.archive import load_record
    from agent.runs.sweep import load_sweep_record, plan

    out = synthetic_sweep(tmp_path, seeds=(0, 1))
    write_report(out, tmp_path / "report", with_figures=False)
    markdown = (tmp_path / "report" / "summary.md").read_text()
    assert (
        "| configuration | forgetting (mm) | commands around the goals, first fifth | last fifth |"
        in markdown
    )
    run = plan(load_sweep_record(out), out)[0]
    record = load_record(run)
    # the synthetic runs choose goal 2 for their first 20-24 iterations, then goal 0 to the end
    # (100): goal 2 is at most 80 iterations unpractised, too young to count; every command
    # sits at 0 or 75 mm on x, y = 0, over 100 mm from both learnable goals
    assert forgetting_mm(record) is None
    assert goal_density_late(record) == pytest.approx(0.0)
    assert f"| {run.config_name} | – | 0 ± 0 [0, 0] | 0 ± 0 [0, 0] |" in markdown


def test_a_goal_never_chosen_has_no_last_choice_and_no_pair():
    assert last_chosen(np.array([1, 1]), 3, np.array([0, 2])).tolist() == [[-1, -1, -1], [-1, 1, -1]]


def test_the_memory_s_content_by_hand():
    from agent.learner.memory import EpisodicMemory
    from agent.learner.metrics import sample_spread

    memory = EpisodicMemory(4, 0.1, "paper", 2)
    assert memory.content_summary() == (0, 0.0, 0.0)
    motor = np.array([[0.1, 0.1], [0.1, 0.1], [0.9, 0.9], [0.5, 0.5]])  # a duplicate
    codes = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])
    memory.add(motor, codes, np.random.default_rng(0))
    distinct, cover, variance = memory.content_summary()
    assert distinct == 3
    assert cover == pytest.approx(sample_spread(motor, 0.0, 1.0, 1 / 15))
    # codes' mean (0.5, 0.5): squared distances 0.5, 0.5, 2.5, 2.5 -> 1.5
    assert variance == pytest.approx(1.5)


def test_the_report_prints_the_memory_s_content_at_the_last_evaluation(tmp_path):
    from test_report import synthetic_sweep

    from agent.results.report import write_report

    out = synthetic_sweep(tmp_path, seeds=(0, 1))
    for seed, run_dir in enumerate(sorted(out.glob("mem_size-2_mode-lp_lp_rule-paper/seed-*"))):
        metrics = dict(np.load(run_dir / "metrics.npz"))
        evaluations = len(metrics["eval_iteration"])
        metrics["eval_memory_distinct"] = np.full(evaluations, 20 + 2 * seed)
        metrics["eval_memory_spread"] = np.full(evaluations, 0.5)
        metrics["eval_memory_code_variance"] = np.full(evaluations, 3.0)
        np.savez(run_dir / "metrics.npz", **metrics)
    write_report(out, tmp_path / "report", with_figures=False)
    section = (tmp_path / "report" / "summary.md").read_text().split("| configuration | forgetting (mm)")[1]
    rows = {line.split(" | ")[0][2:]: line for line in section.split("\n\n")[0].splitlines()[2:]}
    assert rows["mem_size-2_mode-lp_lp_rule-paper"].endswith(
        "| 21 ± 1.4 [8.29, 33.7] | 0.5 ± 0 [0.5, 0.5] | 3 ± 0 [3, 3] |"
    ), rows
    assert rows["mem_size-0_mode-lp_lp_rule-paper"].endswith("| – | – | – |"), "runs that did not log it"
