"""The evaluation the loop logs every ``loop.metrics_every`` iterations: the models scored on
what the run is tested on (agent.learner.targets.Targets)."""

from __future__ import annotations

import numpy as np
import torch

from agent.learner.codes import code_columns
from agent.learner.loop_state import LoopState
from agent.learner.metrics import r_squared
from agent.learner.targets import Targets
from agent.networks.fit_paths import Model


def model_errors(
    forward: Model, inverse: Model, targets: Targets, modality: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Squared Euclidean errors (T,) of a modality's forward and inverse models on each test
    image (their means are the test MSEs), and the inverse model's (G, 2) predictions of the
    goals' positions."""
    columns = code_columns(modality)
    test_motor = torch.from_numpy(targets.test_motor).float()
    test_codes = torch.from_numpy(np.ascontiguousarray(targets.test_codes[:, columns])).float()
    forward_errors = (forward.predict(test_motor) - test_codes).pow(2).sum(1).double().numpy()
    inverse_errors = (inverse.predict(test_codes) - test_motor).pow(2).sum(1).double().numpy()
    goal_codes = torch.from_numpy(np.ascontiguousarray(targets.goal_codes[:, columns])).float()
    return forward_errors, inverse_errors, inverse.predict(goal_codes).numpy()


def goal_error_mm(goal_prediction: np.ndarray, targets: Targets) -> float:
    """Mean distance in mm of predicted goal positions to the goals'."""
    return float(
        (np.linalg.norm(goal_prediction - targets.goal_motor, axis=1) * targets.motor.span_mm).mean()
    )


def evaluate(state: LoopState, targets: Targets) -> None:
    """Log test-set MSEs (mean squared Euclidean error per sample), R² against the
    mean predictor, and the goal predictions with their mean error in mm, all of the first
    modality; then each part of the loop records what it adds (agent.learner.parts), on the
    targets as the parts give them (an online CAE's current codes, say)."""
    log = state.log
    for part in state.parts:
        targets = part.evaluation_targets(targets)
    forward_errors, inverse_errors, goal_prediction = model_errors(state.forward, state.inverse, targets)
    forward_error, inverse_error = float(forward_errors.mean()), float(inverse_errors.mean())
    for part in state.parts:
        part.on_evaluation(state, targets)
    log.eval_iteration.append(state.iteration)
    log.eval_fits.append(log.total_fits)
    log.eval_samples.append(log.total_samples)
    log.eval_forward_sq_error.append(forward_errors)
    log.eval_inverse_sq_error.append(inverse_errors)
    log.eval_forward_mse.append(forward_error)
    log.eval_inverse_mse.append(inverse_error)
    log.eval_forward_r2.append(float(r_squared(forward_error, targets.forward_baseline)))
    log.eval_inverse_r2.append(float(r_squared(inverse_error, targets.inverse_baseline)))
    log.eval_goal_error_mm.append(goal_error_mm(goal_prediction, targets))
    log.eval_goal_prediction.append(goal_prediction)
    log.eval_memory_fill.append(state.memory.size)
    distinct, spread, code_variance = state.memory.content_summary()
    log.eval_memory_distinct.append(distinct)
    log.eval_memory_spread.append(spread)
    log.eval_memory_code_variance.append(code_variance)
