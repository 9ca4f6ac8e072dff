"""Recovery after the bed changed (``[growth]``): how many iterations the goal error on the
changed goals takes to come back to within a margin of what it was before the change.

Two measures: :func:`recovery_time`, within 10 % of the one evaluation before the change
(the worlds sweep's pre-registered ``recovery_iterations``); and :func:`recovery_beyond_noise`,
which first asks whether the error rose at all beyond its own noise, the spread of the last
:data:`NOISE_EVALUATIONS` evaluations before the change, and counts the iterations back into
that band only where it did (``recovery_beyond_noise_iterations``).

Pure functions of a run's arrays (metrics.npz and setup.npz, see agent.learner.growth).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from agent.learner.motor import MotorSpace


def goal_error_mm_of(
    eval_goal_prediction: np.ndarray, goal_motor: np.ndarray, span_mm: float, goals: np.ndarray
) -> np.ndarray:
    """(E,) mean distance in mm of the inverse model's predictions of the ``goals`` (a (G,)
    bool mask) to their positions, at each evaluation; NaN where no goal is in the mask."""
    predictions = np.asarray(eval_goal_prediction, np.float64)[:, np.asarray(goals, bool)]
    if not predictions.shape[1]:
        return np.full(len(predictions), np.nan)
    distances = np.linalg.norm(predictions - np.asarray(goal_motor)[np.asarray(goals, bool)], axis=2)
    return distances.mean(axis=1) * span_mm


def recovery_time(
    eval_iteration: np.ndarray,
    error: np.ndarray,
    change_iteration: int,
    within_percent: float = 10.0,
    until: int | None = None,
) -> int | None:
    """Iterations from the change at ``change_iteration`` to the first evaluation (at or after
    it, before ``until``) whose ``error`` is within ``within_percent`` % above the last one
    before the change; None if it never gets there. An evaluation at the change's iteration
    already sees the new bed."""
    iterations, errors = np.asarray(eval_iteration), np.asarray(error, np.float64)
    before = iterations < change_iteration
    if not before.any():
        raise ValueError(f"no evaluation before the change at iteration {change_iteration} to recover to")
    reference = errors[before][-1]
    after = iterations >= change_iteration
    if until is not None:
        after &= iterations < until
    recovered = np.flatnonzero(after & (errors <= reference * (1 + within_percent / 100)))
    return int(iterations[recovered[0]] - change_iteration) if recovered.size else None


NOISE_EVALUATIONS = 4
NOISE_SDS = 2.0


def recovery_beyond_noise(
    eval_iteration: np.ndarray, error: np.ndarray, change_iteration: int, until: int | None = None
) -> tuple[bool, int | None]:
    """(rose, iterations): whether the ``error`` of an evaluation at or after the change (before
    ``until``) rose above the band of the last :data:`NOISE_EVALUATIONS` evaluations before it
    (their mean + :data:`NOISE_SDS` sd), and if so the iterations from the change to the first
    evaluation after that rise back inside the band (None: never)."""
    iterations, errors = np.asarray(eval_iteration), np.asarray(error, np.float64)
    before = errors[iterations < change_iteration][-NOISE_EVALUATIONS:]
    if len(before) < 2:
        raise ValueError(
            f"{len(before)} evaluation(s) before the change at iteration {change_iteration}; its noise "
            "needs 2 or more: evaluate more often (loop.metrics_every) or change the bed later"
        )
    band = before.mean() + NOISE_SDS * before.std(ddof=1)
    after = np.flatnonzero((iterations >= change_iteration) & (iterations < (until or np.inf)))
    risen = after[errors[after] > band]
    if not risen.size:
        return False, None
    back = after[(after > risen[0]) & (errors[after] <= band)]
    return True, int(iterations[back[0]] - change_iteration) if back.size else None


def _changed_goal_errors(
    metrics: Mapping[str, np.ndarray], setup: Mapping[str, np.ndarray]
) -> list[tuple[int, np.ndarray, int | None]]:
    """Per change of the bed: its iteration, the error on the goals it changed, and the next change's."""
    motor = MotorSpace.of_setup(dict(setup))
    goal_motor = motor.to_motor(np.asarray(setup["goal_position_mm"], np.float64))
    changes = [int(iteration) for iteration in metrics["growth_iteration"]]
    return [
        (
            change,
            goal_error_mm_of(
                metrics["eval_goal_prediction"],
                goal_motor,
                motor.span_mm,
                metrics["growth_goal_changed"][index],
            ),
            changes[index + 1] if index + 1 < len(changes) else None,
        )
        for index, change in enumerate(changes)
    ]


def recovery_times_beyond_noise(
    metrics: Mapping[str, np.ndarray], setup: Mapping[str, np.ndarray]
) -> list[tuple[bool, int | None]]:
    """:func:`recovery_beyond_noise` of each change of a run, on the goals it changed."""
    return [
        recovery_beyond_noise(metrics["eval_iteration"], error, change, until)
        for change, error, until in _changed_goal_errors(metrics, setup)
    ]


def recovery_times(
    metrics: Mapping[str, np.ndarray], setup: Mapping[str, np.ndarray], within_percent: float = 10.0
) -> list[int | None]:
    """:func:`recovery_time` of each change of a run (``growth_iteration``), on the goals it
    changed (``growth_goal_changed``), each up to the next change."""
    return [
        recovery_time(metrics["eval_iteration"], error, change, within_percent, until)
        for change, error, until in _changed_goal_errors(metrics, setup)
    ]
