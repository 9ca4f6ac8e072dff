"""Goals that move during a run (``goals.strategy = "som-online"``): the nodes of a
self-organising map trained on what the camera sees."""

from __future__ import annotations

import numpy as np
import torch

from agent.learner.config import LearnerConfig
from agent.learner.parts import LoopPart, LoopView, PartInputs, Step
from agent.learner.som import SelfOrganisingMap
from agent.learner.targets import Targets


class OnlineGoals(LoopPart):
    """Goals that organise themselves during a run: the nodes of a map trained on the codes
    of every camera sample. Its rate and radius fall linearly over the run, from ``rate`` to a
    tenth of it and from ``radius`` to 0.5 grid cells. The loop's part for
    ``goals.strategy = "som-online"``."""

    key = "moving_goals"

    @classmethod
    def enabled(cls, config: LearnerConfig) -> bool:
        return config.goals.strategy == "som-online"

    @classmethod
    def build(cls, config: LearnerConfig, inputs: PartInputs) -> OnlineGoals:
        goals = config.goals
        return cls(inputs.targets.goal_codes, goals.som_rate, goals.som_radius, config.iterations)

    def __init__(self, initial_codes: np.ndarray, rate: float, radius: float, iterations: int) -> None:
        self.som = SelfOrganisingMap(initial_codes)
        self.rate, self.radius, self.iterations = rate, radius, iterations
        self.evaluated_codes: list[np.ndarray] = []  # the goals at each evaluation
        self.evaluated_predictions: list[np.ndarray] = []  # the inverse model's motor for each

    @property
    def codes(self) -> np.ndarray:
        """The current goals: (G, 32), one per node."""
        return self.som.weights

    def aimed_goal_codes(self, codes: np.ndarray) -> np.ndarray:
        return self.codes

    def on_samples(self, step: Step) -> None:
        self.observe(step.codes, step.iteration)

    def on_evaluation(self, state: LoopView, targets: Targets) -> None:
        moving = torch.from_numpy(self.codes).float()
        self.record(state.inverse.predict(moving).double().numpy())

    def observe(self, codes: np.ndarray, iteration: int) -> None:
        """Train the map on the codes of one iteration's samples."""
        fraction = min(iteration / self.iterations, 1.0)
        rate = self.rate * (1 - 0.9 * fraction)
        radius = max(self.radius * (1 - fraction), 0.5)
        self.som.present(codes, rate, radius)

    def record(self, predicted_motor: np.ndarray) -> None:
        """Keep the goals of an evaluation and where the inverse model puts them."""
        self.evaluated_codes.append(self.codes.copy())
        self.evaluated_predictions.append(np.asarray(predicted_motor, np.float64))

    def arrays(self) -> dict[str, np.ndarray]:
        """``eval_som_code`` (E, G, 32) and ``eval_som_prediction`` (E, G, 2, motor units)."""
        return {
            "eval_som_code": np.array(self.evaluated_codes, np.float64),
            "eval_som_prediction": np.array(self.evaluated_predictions, np.float64),
        }

    def state_dict(self) -> dict:
        return {
            "weights": self.som.weights.copy(),
            "evaluated_codes": list(self.evaluated_codes),
            "evaluated_predictions": list(self.evaluated_predictions),
        }

    def load_state_dict(self, state: dict) -> None:
        self.som.weights[:] = state["weights"]
        self.evaluated_codes = list(state["evaluated_codes"])
        self.evaluated_predictions = list(state["evaluated_predictions"])
