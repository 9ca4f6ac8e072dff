"""The metrics the paper's claims are tested on, by hand on small constructed runs: forgetting
under a blocked schedule, early against late learning, the memory's duplicates."""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.early_late import early_late, early_late_window
from agent.learner.memory import EpisodicMemory, duplicate_share
from agent.learner.retention import block_forgetting
from agent.results.run_metrics import (
    RUN_METRICS,
    block_forgetting_mm,
    learnable_r2_early_late,
    memory_code_variance,
    memory_duplicate_share,
)

# 4 goals in 2 blocks (goals 0 and 2 first, then 1 and 3) over 20 iterations, evaluated every 5
EVAL_ITERATION = np.array([0, 5, 10, 15, 20])
GOAL_BLOCK = np.array([0, 1, 0, 1])
ERRORS = np.array(
    [
        [100.0, 100.0, 100.0, 100.0],
        [60.0, 90.0, 40.0, 90.0],
        [20.0, 90.0, 30.0, 90.0],  # block 0's phase ends here: (20 + 30) / 2 = 25
        [30.0, 50.0, 40.0, 30.0],
        [45.0, 10.0, 55.0, 20.0],  # the run's end: block 0 at 50, block 1 at 15
    ]
)


def test_block_forgetting_is_the_rise_from_the_end_of_the_block_s_phase_to_the_end_of_the_run():
    summary = block_forgetting(ERRORS, EVAL_ITERATION, GOAL_BLOCK, np.array([10, 20]))
    first, last = summary["by_block"]
    assert first == {
        "block": 0,
        "goals": [0, 2],
        "phase_end": 10,
        "evaluated_at": 10,
        "error_at_phase_end": 25.0,
        "error_at_run_end": 50.0,
        "rise": 25.0,
    }
    assert (last["error_at_phase_end"], last["error_at_run_end"], last["rise"]) == (15.0, 15.0, 0.0)
    assert summary["mean_rise"] == 25.0  # the last block's phase ends with the run: left out


def test_a_phase_that_ends_between_evaluations_is_read_at_the_evaluation_before_its_end():
    summary = block_forgetting(ERRORS, EVAL_ITERATION, GOAL_BLOCK, np.array([12, 20]))
    first = summary["by_block"][0]
    assert (first["evaluated_at"], first["error_at_phase_end"], first["rise"]) == (10, 25.0, 25.0)


def _record(**extra) -> dict[str, np.ndarray]:
    """Goals at x 100, 200, 300, 400 mm (y 0) of a 0-1000 mm workspace, predicted ERRORS mm off on x."""
    goals = np.array([[100.0, 0.0], [200.0, 0.0], [300.0, 0.0], [400.0, 0.0]])
    prediction = (goals[None] + np.stack([ERRORS, np.zeros_like(ERRORS)], axis=2)) / 1000.0
    return {
        "goal_position_mm": goals,
        "workspace_mm": np.array([0.0, 1000.0]),
        "eval_goal_prediction": prediction,
        "eval_iteration": EVAL_ITERATION,
        "it_goal": np.zeros(20, np.int64),
    } | extra


def test_the_run_metric_reads_the_schedule_from_the_record():
    assert block_forgetting_mm(_record()) is None  # a free schedule
    record = _record(goal_block=GOAL_BLOCK, block_phase_end=np.array([10, 20]))
    assert block_forgetting_mm(record) == pytest.approx(25.0)
    assert RUN_METRICS["block_forgetting_mm"].higher_is_better is False


def test_the_early_and_late_window_is_1000_iterations_or_a_fifth_of_a_shorter_run():
    assert early_late_window(5000) == 1000 and early_late_window(20_000) == 1000
    assert early_late_window(1500) == 300 and early_late_window(3) == 1


def test_early_and_late_average_the_evaluations_after_the_window_s_iterations():
    iterations = np.arange(0, 5001, 500)  # 0, 500, ..., 5000
    values = iterations / 100.0
    # early: the evaluations at 500 and 1000 (not 0, before any learning): (5 + 10) / 2;
    # late: those at 4500 and 5000 (4000 closes the iterations before the window): (45 + 50) / 2
    assert early_late(values, iterations, 5000) == {"iterations": 1000, "early": 7.5, "late": 47.5}
    # 100 iterations: a fifth, 20; evaluations every 10
    iterations = np.arange(0, 101, 10)
    assert early_late(iterations * 1.0, iterations, 100) == {"iterations": 20, "early": 15.0, "late": 95.0}
    assert early_late(np.array([1.0]), np.array([0]), 100)["early"] is None


def test_early_and_late_r2_on_the_learnable_test_images():
    iterations = np.arange(0, 101, 10)
    # 3 test images, the third unlearnable (its error 9 must not count); the learnable codes
    # (1, 0) and (-1, 0): their mean predictor's MSE is 1, and both errors fall from 1 to 0,
    # so R² = t / 100 at the evaluation after iteration t
    falling = np.linspace(1.0, 0.0, 11)
    record = {
        "eval_iteration": iterations,
        "it_goal": np.zeros(100, np.int64),
        "test_position_mm": np.zeros((3, 2)),
        "test_learnable": np.array([True, True, False]),
        "test_code": np.array([[1.0, 0.0], [-1.0, 0.0], [5.0, 5.0]]),
        "eval_forward_sq_error": np.stack([falling, falling, np.full(11, 9.0)], axis=1),
    }
    # a fifth of 100 iterations: early = the evaluations at 10 and 20, late = at 90 and 100
    assert learnable_r2_early_late(record, "forward", "early") == pytest.approx(0.15)
    assert learnable_r2_early_late(record, "forward", "late") == pytest.approx(0.95)
    assert RUN_METRICS["late_forward_r2"].compute(record) == pytest.approx(0.95)
    assert RUN_METRICS["early_inverse_r2"].higher_is_better


def test_the_share_of_duplicates_in_memory_by_hand():
    assert duplicate_share(3, 4) == 0.25 and duplicate_share(0, 0) is None and duplicate_share(-1, 4) is None
    memory = EpisodicMemory(4, 0.1, "paper", 2)
    motor = np.array([[0.1, 0.1], [0.1, 0.1], [0.1, 0.1], [0.5, 0.5]])  # 3 of one position
    memory.add(motor, np.zeros((4, 2)), np.random.default_rng(0))
    distinct, _, _ = memory.content_summary()
    assert duplicate_share(distinct, memory.size) == 0.5  # 2 distinct of 4


def test_the_memory_s_last_evaluation_gives_its_duplicates_and_code_variance():
    record = {
        "eval_memory_fill": np.array([0, 8, 16]),
        "eval_memory_distinct": np.array([0, 8, 12]),
        "eval_memory_code_variance": np.array([0.0, 2.0, 1.5]),
    }
    assert memory_duplicate_share(record) == 0.25 and memory_code_variance(record) == 1.5
    empty = {key: np.zeros(3, int) for key in record}
    assert memory_duplicate_share(empty) is None and memory_code_variance(empty) is None
    older = {
        "eval_memory_fill": np.array([16]),
        "eval_memory_distinct": np.array([-1]),
    }  # before it was logged
    assert memory_duplicate_share(older) is None and memory_code_variance(older) is None
