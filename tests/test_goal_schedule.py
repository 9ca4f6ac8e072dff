"""Blocked goal schedules (agent.learner.schedule): which goals may be chosen when, the strips
the commands keep to, the config's checks, and a short live run under each schedule."""

from __future__ import annotations

import json

import numpy as np
import pytest
from small_runs import small_run_config

from agent.learner.config import InterestConfig
from agent.learner.interest import InterestModel
from agent.learner.schedule import choose_in_block, goal_schedule, in_strip, schedule_setup
from agent.runs.config import RunConfig, with_overrides

# 6 goals (x, y in motor units); by x then y: 4 (0.05), 1 (0.1, 0.2), 5 (0.1, 0.9), 0 (0.5),
# 3 (0.6), 2 (0.95)
GOALS = np.array([[0.5, 0.5], [0.1, 0.2], [0.95, 0.1], [0.6, 0.3], [0.05, 0.7], [0.1, 0.9]])


def test_free_is_no_schedule():
    assert goal_schedule("free", 3, 10, GOALS) is None
    assert schedule_setup(None, 6) == {}


def test_blocks_follow_the_goals_x_positions_and_phases_split_the_iterations():
    schedule = goal_schedule("blocked", 3, 10, GOALS)
    assert [block.tolist() for block in schedule.blocks] == [[1, 4], [0, 5], [2, 3]]
    # 10 iterations in 3 phases: ceil(10/3) = 4, ceil(20/3) = 7, 10
    assert schedule.phase_ends.tolist() == [4, 7, 10]
    assert [schedule.phase_at(i) for i in range(10)] == [0, 0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert schedule.strips is None
    assert schedule.goal_block(6).tolist() == [1, 0, 2, 2, 0, 1]
    setup = schedule_setup(schedule, 6)
    assert setup["goal_block"].tolist() == [1, 0, 2, 2, 0, 1]
    assert setup["block_phase_end"].tolist() == [4, 7, 10]
    command = np.array([0.9, 0.9])
    assert schedule.keep_command(command, True, 0) is command  # no strips: as it is


def test_the_strips_end_halfway_between_neighbouring_blocks():
    schedule = goal_schedule("blocked-region", 3, 10, GOALS)
    # block 0's goals reach x 0.1, block 1's start at 0.1 (goal 5) and reach 0.5, block 2's start at 0.6
    np.testing.assert_allclose(schedule.strips, [[0.0, 0.1], [0.1, 0.55], [0.55, 1.0]])
    # a random command is rescaled into the strip, the inverse model's clipped to it
    np.testing.assert_allclose(in_strip(np.array([0.5, 0.3]), True, np.array([0.55, 1.0])), [0.775, 0.3])
    np.testing.assert_allclose(in_strip(np.array([0.2, 0.3]), False, np.array([0.55, 1.0])), [0.55, 0.3])
    np.testing.assert_allclose(in_strip(np.array([0.7, 0.3]), False, np.array([0.55, 1.0])), [0.7, 0.3])
    np.testing.assert_allclose(schedule.keep_command(np.array([0.5, 0.3]), True, 8), [0.775, 0.3])
    np.testing.assert_allclose(schedule.keep_command(np.array([0.5, 0.3]), True, 0), [0.05, 0.3])


def test_the_choice_in_a_block_is_the_interest_model_s_rule_over_its_goals_alone():
    interest = InterestModel(6, InterestConfig(p_random_goal=0.0))
    rng = np.random.default_rng(0)
    # nothing attempted in the block yet: a uniform fallback among its goals only
    first = {choose_in_block(interest, rng, 1, np.array([2, 3]))[0] for _ in range(40)}
    assert first == {2, 3}
    interest.attempts[:] = 1
    interest.lp[:] = [0.1, 0.2, 0.3, 0.05, 0.9, 0.8]  # goal 4 is the best, outside the block
    goal, modality, choice = choose_in_block(interest, rng, 1, np.array([0, 3, 5]))
    assert (goal, modality, choice.goal, choice.random) == (5, 0, 5, False)


def test_two_modalities_choose_among_the_block_s_goal_modality_pairs():
    interest = InterestModel(6, InterestConfig(p_random_goal=0.0))  # 3 goals x 2 modalities
    interest.attempts[:] = 1
    interest.lp[:] = [0.1, 0.2, 0.3, 0.7, 0.9, 0.8]  # pair 4 = goal 2, modality 0
    goal, modality, choice = choose_in_block(interest, np.random.default_rng(0), 2, np.array([0, 1]))
    assert (goal, modality, choice.goal) == (1, 1, 3)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"goals.schedule": "phases"}, r"goals.schedule = 'phases'; choose one of free, blocked, blocked-"),
        ({"goals.schedule": "blocked", "goals.blocks": 1}, r"goals.blocks = 1: .* needs between 2 blocks"),
        ({"goals.schedule": "blocked", "goals.blocks": 10}, r"goals.blocks = 10: .*goals.count = 9"),
        (
            {"goals.schedule": "blocked", "goals.unreachable": 2},
            r"goals.unreachable = 2 with goals.schedule = 'blocked'.*set goals.unreachable = 0",
        ),
        ({"goals.schedule": "blocked-region", "goals.strategy": "som-online"}, r"'som-online' moves"),
        (
            {"goals.schedule": "blocked", "loop.budget": "samples", "loop.budget_amount": 100},
            r"loop.budget = 'samples'.*set loop.budget = 'iterations'",
        ),
        ({"goals.schedule": "blocked", "iterations": 2}, r"iterations = 2 is fewer than goals.blocks = 3"),
        (
            {"goals.schedule": "blocked", "interest.mode": "regions", "interest.lp_rule": "competence"},
            r"interest.mode = 'regions': .*set interest.mode = 'lp' or goals.schedule = 'free'",
        ),
        ({"goals.schedule": "blocked-region", "interest.mode": "oracle"}, r"interest.mode = 'oracle'"),
        (
            {"goals.schedule": "blocked", "world.distractor": "wind", "world.dose": 0.1},
            r"world.distractor = 'wind': .*set world.distractor = 'none' or goals.schedule = 'free'",
        ),
    ],
)
def test_a_schedule_the_run_cannot_follow_is_refused_naming_the_field_and_the_fix(overrides, message):
    with pytest.raises(ValueError, match=message):
        with_overrides(RunConfig(), overrides)


def test_the_default_is_the_free_schedule_which_reads_no_blocks():
    from agent.runs.config_diff import config_differences

    assert RunConfig().goals.schedule == "free" and RunConfig().goals.blocks == 3
    assert config_differences({"goals": {"blocks": 5}}, RunConfig()) == []
    blocked = with_overrides(RunConfig(), {"goals.schedule": "blocked"})
    assert config_differences({"goals": {"schedule": "blocked", "blocks": 5}}, blocked) == [
        ("goals.blocks", 5, 3)
    ]


def _blocked_run(assets, tmp_path, schedule):
    from agent.runs.run import start_run

    config = small_run_config(
        assets,
        iterations=30,
        **{"goals.schedule": schedule, "goals.count": 6, "loop.metrics_every": 5, "memory.mem_size": 2},
    )
    out = tmp_path / schedule
    summary = start_run(config, out, progress=False)
    return summary, dict(np.load(out / "metrics.npz")), dict(np.load(out / "setup.npz"))


def test_a_blocked_run_chooses_each_phase_s_goals_and_keeps_to_its_strip(assets, tmp_path):
    from agent.runs.archive import compact_record

    summary, metrics, setup = _blocked_run(assets, tmp_path, "blocked-region")
    block = setup["goal_block"]
    assert setup["block_phase_end"].tolist() == [10, 20, 30]
    phases = np.repeat([0, 1, 2], 10)
    assert (block[metrics["it_goal"]] == phases).all()
    motor = (setup["goal_position_mm"] - setup["workspace_mm"][0]) / np.ptp(setup["workspace_mm"])
    strips = goal_schedule("blocked-region", 3, 30, motor).strips
    x = metrics["it_command"][:, 0]
    assert ((x >= strips[phases, 0] - 1e-12) & (x <= strips[phases, 1] + 1e-12)).all()
    # the summary's block forgetting, from the logged goal predictions
    errors = np.linalg.norm(metrics["eval_goal_prediction"] - motor, axis=2) * np.ptp(setup["workspace_mm"])
    by_block = summary["block_forgetting"]["by_block"]
    assert [b["evaluated_at"] for b in by_block] == [10, 20, 30]
    for b in by_block:
        members = block == b["block"]
        at = list(metrics["eval_iteration"]).index(b["phase_end"])
        assert b["error_at_phase_end"] == pytest.approx(errors[at, members].mean())
        assert b["rise"] == pytest.approx(errors[-1, members].mean() - errors[at, members].mean())
    earlier = [b["rise"] for b in by_block[:2]]  # the last phase ends with the run
    assert summary["block_forgetting"]["mean_rise"] == pytest.approx(np.mean(earlier))
    assert json.loads((tmp_path / "blocked-region" / "summary.json").read_text())["block_forgetting"]
    record = compact_record(tmp_path / "blocked-region")
    assert record["goal_block"].tolist() == block.tolist()


def test_a_free_run_records_no_schedule(assets, tmp_path):
    summary, metrics, setup = _blocked_run(assets, tmp_path, "free")
    assert "goal_block" not in setup and "block_phase_end" not in setup
    assert summary["block_forgetting"] is None
    # early and late over a fifth of the 30 iterations: the evaluation at 5, and those at 25 and 30
    forward = metrics["eval_forward_mse"]
    assert metrics["eval_iteration"].tolist() == [0, 5, 10, 15, 20, 25, 30]
    early_late = summary["early_late"]["forward_mse"]
    assert early_late["iterations"] == 6 and early_late["early"] == pytest.approx(forward[1])
    assert early_late["late"] == pytest.approx(forward[5:].mean())
    distinct, fill = metrics["eval_memory_distinct"][-1], metrics["eval_memory_fill"][-1]
    assert summary["memory_duplicate_share"] == pytest.approx(1 - distinct / fill)


def test_region_and_distractor_placement_keys_are_unread_outside_their_modes():
    from agent.runs.config_diff import config_differences

    recorded = {"interest": {"region_split": 20}, "world": {"mirrored": True}}
    assert config_differences(recorded, RunConfig()) == []
    regions = with_overrides(RunConfig(), {"interest.mode": "regions", "interest.lp_rule": "competence"})
    assert ("interest.region_split", 20, 50) in config_differences(recorded, regions)
