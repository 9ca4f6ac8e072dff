"""The goal-choice and goal-error metrics of the positive control, by hand on a small record."""

from __future__ import annotations

import numpy as np
import pytest

from agent.results.run_metrics import (
    RUN_METRICS,
    late_off_learnable_goal_share,
    learnable_goal_error_median_mm,
    learnable_goal_error_mm,
    learnable_goal_failure_share,
    learnable_r2,
)


def _record() -> dict[str, np.ndarray]:
    """4 goals (goal 3 unreachable) on a 0-1000 mm workspace, 5 evaluations: the last one
    (20 % of 5) misses goals 0-3 by 10, 20, 90 and 500 mm along x."""
    goals = np.array([[100.0, 100.0], [200.0, 200.0], [300.0, 300.0], [400.0, 400.0]])
    predicted = np.repeat(goals[None] / 1000, 5, axis=0)
    predicted[-1, :, 0] += np.array([10.0, 20.0, 90.0, 500.0]) / 1000
    return {
        "goal_position_mm": goals,
        "goal_class": np.array([0, 0, 0, 2]),
        "workspace_mm": np.array([0.0, 1000.0]),
        "eval_goal_prediction": predicted,
        # 10 iterations: the first half on goal 3 four times, the second half once
        "it_goal": np.array([3, 3, 3, 3, 0, 1, 2, 3, 0, 1]),
    }


def test_goal_error_mean_median_and_failures_over_the_learnable_goals_of_the_last_evaluations():
    record = _record()
    assert learnable_goal_error_mm(record) == pytest.approx(40.0)
    assert learnable_goal_error_median_mm(record) == pytest.approx(20.0)
    assert learnable_goal_failure_share(record) == pytest.approx(1 / 3), (
        "90 mm > 50 mm; goal 3 is not counted"
    )
    record["goal_class"] = np.full(4, 2)
    assert learnable_goal_error_median_mm(record) is None and learnable_goal_failure_share(record) is None


def test_the_late_share_counts_only_the_second_half_of_the_run():
    assert late_off_learnable_goal_share(_record()) == pytest.approx(1 / 5)
    assert RUN_METRICS["late_off_learnable_goal_share"].higher_is_better is False


def test_labels_hold_where_every_labelled_goal_is_missed_by_5x_the_learnable_median():
    from agent.results.label_check import label_rows, outcome_mode

    held, unlabelled, too_close = _record(), _record(), _record()
    unlabelled["goal_class"] = np.zeros(4, np.int64)
    too_close["goal_class"] = np.array([0, 0, 2, 0])  # learnable 10, 20, 500 mm: median 20
    too_close["eval_goal_prediction"][-1, 2, 0] -= 20 / 1000  # the labelled goal at 70 mm: 3.5x
    rows = label_rows([0, 1, 2], [held, unlabelled, too_close])
    assert rows[0] == {
        "seed": 0,
        "k": 1,
        "learnable_median_mm": pytest.approx(20.0),
        "labelled_min_mm": pytest.approx(500.0),
        "labelled_median_mm": pytest.approx(500.0),
        "min_ratio": pytest.approx(25.0),
        "holds": True,
    }
    assert rows[1]["k"] == 0 and not rows[1]["holds"], "k = 0: nothing to label"
    assert rows[2]["min_ratio"] == pytest.approx(3.5) and not rows[2]["holds"]
    assert outcome_mode(["lp", "babbling", "oracle"]) == "oracle" and outcome_mode(["lp"]) is None


def _growth_record(error_mm: np.ndarray) -> dict[str, np.ndarray]:
    """A bed changed at iteration 50 (evaluations every 10), goal 0 changed with ``error_mm``."""
    prediction = np.zeros((len(error_mm), 2, 2))
    prediction[:, 0, 0] = error_mm / 750.0  # goal 0 at (0, 0), missed along x
    prediction[:, 1] = 0.5  # goal 1 (unchanged) exact
    return {
        "eval_iteration": np.arange(len(error_mm)) * 10,
        "eval_goal_prediction": prediction,
        "goal_position_mm": np.array([[0.0, 0.0], [375.0, 375.0]]),
        "workspace_mm": np.array([0.0, 750.0]),
        "growth_iteration": np.array([50]),
        "growth_goal_changed": np.array([[True, False]]),
    }


def test_recovery_beyond_noise_counts_only_a_rise_out_of_the_band_and_the_way_back_into_it():
    from agent.results.recovery import recovery_beyond_noise
    from agent.results.run_metrics import recovery_beyond_noise_iterations, recovery_iterations

    # before the change 42, 38, 42, 38 (the last four): mean 40, sd 2.31, band 44.6
    before = [50.0, 42.0, 38.0, 42.0, 38.0]
    risen = _growth_record(np.array([*before, 90.0, 60.0, 44.0, 40.0, 41.0, 39.0]))
    assert recovery_beyond_noise_iterations(risen) == 20.0, "out at 50, back inside at 70"
    # a change the error rides out within its noise: nothing to recover from, where the 10 %
    # rule (of the one evaluation before, 38: up to 41.8) counts 20 iterations for 44 and 43
    ridden = _growth_record(np.array([*before, 44.0, 43.0, 40.0, 41.0, 40.0, 39.0]))
    assert recovery_iterations(ridden) == 20.0
    assert recovery_beyond_noise_iterations(ridden) is None
    assert recovery_beyond_noise(ridden["eval_iteration"], np.array([*before, 44.0] + [40.0] * 5), 50) == (
        False,
        None,
    )
    never = _growth_record(np.array([*before, 90.0, 80.0, 70.0, 60.0, 50.0, 48.0]))
    assert recovery_beyond_noise_iterations(never) is None
    with pytest.raises(ValueError, match="1 evaluation"):
        recovery_beyond_noise(np.array([0, 10, 20]), np.array([40.0, 90.0, 40.0]), 10)


def _r2_record(learnable: list[bool]) -> dict[str, np.ndarray]:
    """4 test images along x of a 0-1000 mm workspace at motor x 0, 0.2, 0.6, 1 (total variance
    0.1475) with codes (0, 0), (1, 0), (3, 0), (4, 0) (total variance 2.5); 5 evaluations, the
    last (20 % of 5) with squared errors 0.001, 0.003, 0.09, 0.09 (inverse) and 1, 1, 5, 5
    (forward)."""
    inverse, forward = np.zeros((5, 4)), np.zeros((5, 4))
    inverse[-1], forward[-1] = [0.001, 0.003, 0.09, 0.09], [1.0, 1.0, 5.0, 5.0]
    return {
        "test_position_mm": np.array([[0.0, 0.0], [200.0, 0.0], [600.0, 0.0], [1000.0, 0.0]]),
        "test_code": np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [4.0, 0.0]]),
        "test_learnable": np.array(learnable),
        "workspace_mm": np.array([0.0, 1000.0]),
        "eval_inverse_sq_error": inverse,
        "eval_forward_sq_error": forward,
    }


def test_the_learnable_r2_against_one_common_baseline_per_seed():
    first, second = _r2_record([True, True, False, False]), _r2_record([False, True, True, True])
    # each subset's own variance: images 0, 1: 0.01 (motor), 0.25 (codes); images 1-3: 0.32 / 3, 14 / 9
    assert learnable_r2(first, "inverse") == pytest.approx(1 - 0.002 / 0.01)
    assert learnable_r2(first, "forward") == pytest.approx(1 - 1.0 / 0.25)
    assert learnable_r2(second, "inverse") == pytest.approx(1 - 0.061 / (0.32 / 3))
    assert learnable_r2(second, "forward") == pytest.approx(1 - (11 / 3) / (14 / 9))
    # the whole test set's variance, the same for both subsets
    assert learnable_r2(first, "inverse", "all") == pytest.approx(1 - 0.002 / 0.1475)
    assert learnable_r2(first, "forward", "all") == pytest.approx(1 - 1.0 / 2.5)
    assert learnable_r2(second, "inverse", "all") == pytest.approx(1 - 0.061 / 0.1475)
    assert RUN_METRICS["learnable_inverse_common_r2"].compute(second) == pytest.approx(1 - 0.061 / 0.1475)
    assert RUN_METRICS["learnable_forward_common_r2"].compute(second) == pytest.approx(1 - (11 / 3) / 2.5)
    # an online CAE logs its whole-set baseline at each evaluation: usable with some images unlearnable
    first["eval_forward_mean_predictor_mse"] = np.array([1.0, 1.0, 1.0, 1.0, 4.0])
    assert learnable_r2(first, "forward") is None
    assert learnable_r2(first, "forward", "all") == pytest.approx(1 - 1.0 / 4.0)
    with pytest.raises(ValueError, match="reference = 'some'; choose one of learnable, all"):
        learnable_r2(first, "forward", "some")
