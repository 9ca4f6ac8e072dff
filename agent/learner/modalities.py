"""Several camera modalities (``modality.use``: gray, depth, or both).

Each modality ``m`` in use has its own frozen CAE, forward model (motor -> its code) and
inverse model (its code -> motor), all fitted on the same samples. Codes of all modalities
are stacked side by side: modality ``m``'s code is columns ``m * 32 .. (m + 1) * 32``
(:func:`code_columns`) of the codes of samples, memory, goals and test set.

The choice rule: the interest model holds one learning progress per (goal, modality) pair,
entry ``goal * M + m`` of its G * M entries. It picks the pair of highest LP; its random
choices draw a pair uniformly from all G * M (:func:`choose_goal_and_modality`). The chosen
modality's inverse model turns the goal's code in that modality into the command, and its
forward model's prediction gives the PE that updates that pair's LP. With one modality the
entries are the goals and every draw is as before.

Each modality's images reach its CAE through :func:`agent.learner.camera_images.modality_images`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agent.learner.codes import SampleCodes
from agent.learner.config import LearnerConfig
from agent.learner.evaluation import goal_error_mm, model_errors
from agent.learner.metrics import r_squared
from agent.learner.parts import CodesOf, LoopPart, LoopView, PartInputs, Step
from agent.learner.simulator import Simulator
from agent.learner.targets import Targets
from agent.networks.cae import CAE
from agent.networks.fit_paths import ModelPair

EVALUATIONS = ("forward_mse", "inverse_mse", "forward_r2", "inverse_r2", "goal_error_mm")
"""Test-set scores recorded per modality at every evaluation (see agent.learner.evaluation.evaluate)."""


class Modalities(LoopPart):
    """What several modalities add to a run: the models of modalities after the first
    (checkpointed here; the first's are the loop state's own), the modality chosen at each
    iteration and the test-set scores of every modality at each evaluation; and the frozen
    CAEs, one per modality (not checkpointed). The loop's part for ``modality.use`` other
    than gray."""

    key = "modalities"

    @classmethod
    def enabled(cls, config: LearnerConfig) -> bool:
        return config.modality.names != ("gray",)

    @classmethod
    def build(cls, config: LearnerConfig, inputs: PartInputs) -> Modalities:
        modalities = cls(config.modality.names, inputs.pairs[1:])
        modalities.caes = list(inputs.caes)
        return modalities

    def __init__(self, names: Sequence[str], more_pairs: list[ModelPair]) -> None:
        if len(more_pairs) != len(names) - 1:
            raise ValueError(f"{len(names)} modalities need {len(names) - 1} more model pairs")
        self.names = tuple(names)
        self.more_pairs = more_pairs
        self.caes: list[CAE] = []
        self.chosen: list[int] = []
        self.scores: list[np.ndarray] = []  # (M, len(EVALUATIONS)) per evaluation

    def encoder(self, codes_of: CodesOf, sim: Simulator, cae: CAE) -> CodesOf:
        return self.codes_of(sim)

    def on_samples(self, step: Step) -> None:
        self.chosen.append(step.modality)

    def on_evaluation(self, state: LoopView, targets: Targets) -> None:
        scores = []
        for modality, pair in enumerate(state.pairs):
            forward_errors, inverse_errors, prediction = model_errors(
                pair.forward, pair.inverse, targets, modality
            )
            forward_mse, inverse_mse = float(forward_errors.mean()), float(inverse_errors.mean())
            forward_r2 = r_squared(forward_mse, targets.code_baseline(modality))
            inverse_r2 = r_squared(inverse_mse, targets.inverse_baseline)
            scores.append(
                [forward_mse, inverse_mse, forward_r2, inverse_r2, goal_error_mm(prediction, targets)]
            )
        self.record(np.array(scores))

    def codes_of(self, sim: Simulator) -> CodesOf:
        """``codes(samples)`` -> (N, 32 * M): the samples' codes in every modality, side by side."""
        per_modality = [SampleCodes(sim, cae, name) for cae, name in zip(self.caes, self.names, strict=True)]
        return lambda samples: np.concatenate([codes(samples) for codes in per_modality], axis=1)

    def record(self, scores: np.ndarray) -> None:
        """One evaluation's (M, len(EVALUATIONS)) scores."""
        self.scores.append(np.asarray(scores, np.float64))

    def arrays(self) -> dict[str, np.ndarray]:
        """``it_modality`` (index into ``modality_names`` of setup.npz) and, per score,
        ``eval_modality_<score>`` (E, M)."""
        scores = np.array(self.scores) if self.scores else np.zeros((0, len(self.names), len(EVALUATIONS)))
        return {"it_modality": np.array(self.chosen, np.int64)} | {
            f"eval_modality_{name}": scores[:, :, k] for k, name in enumerate(EVALUATIONS)
        }

    def state_dict(self) -> dict:
        return {
            "models": [(pair.forward.state_dict(), pair.inverse.state_dict()) for pair in self.more_pairs],
            "chosen": list(self.chosen),
            "scores": [s.copy() for s in self.scores],
        }

    def load_state_dict(self, state: dict) -> None:
        for pair, (forward_state, inverse_state) in zip(self.more_pairs, state["models"], strict=True):
            pair.forward.load_state_dict(forward_state)
            pair.inverse.load_state_dict(inverse_state)
        self.chosen = list(state["chosen"])
        self.scores = [np.array(s) for s in state["scores"]]
