"""What the agent aims at and is tested on (:class:`Targets`); the evaluation that scores the
models on them is agent.learner.evaluation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.learner.codes import code_columns
from agent.learner.metrics import mean_predictor_mse
from agent.learner.motor import MotorSpace


@dataclass
class Targets:
    """What the agent aims at and is tested on: goal codes and a test set with known positions.

    Codes are those of every modality in use, side by side (agent.learner.modalities)."""

    goal_codes: np.ndarray  # (G, 32 * M)
    goal_motor: np.ndarray  # (G, 2) normalised ground-truth positions of the goals
    test_codes: np.ndarray  # (T, 32 * M)
    test_motor: np.ndarray  # (T, 2) normalised
    motor: MotorSpace  # how positions map to motor values

    def code_baseline(self, modality: int = 0) -> float:
        """Test MSE of predicting the test set's mean code in ``modality`` (their variance)."""
        return mean_predictor_mse(self.test_codes[:, code_columns(modality)])

    @property
    def forward_baseline(self) -> float:
        """:meth:`code_baseline` of the first modality."""
        return self.code_baseline(0)

    @property
    def inverse_baseline(self) -> float:
        """Test MSE of predicting the test set's mean position (normalised motor units)."""
        return mean_predictor_mse(self.test_motor)
