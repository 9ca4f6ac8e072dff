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

from collections.abc import Callable, Sequence

import numpy as np

from agent.learner.codes import SampleCodes
from agent.learner.interest import InterestModel
from agent.learner.simulator import Samples, Simulator
from agent.networks.cae import CAE, LATENT_SIZE
from agent.networks.fit_paths import ModelPair

EVALUATIONS = ("forward_mse", "inverse_mse", "forward_r2", "inverse_r2", "goal_error_mm")
"""Test-set scores recorded per modality at every evaluation (see agent.learner.loop.evaluate)."""


def code_columns(modality: int) -> slice:
    """Modality ``modality``'s columns of the stacked codes."""
    return slice(modality * LATENT_SIZE, (modality + 1) * LATENT_SIZE)


def choose_goal_and_modality(
    interest: InterestModel, rng: np.random.Generator, modalities: int
) -> tuple[int, int, bool]:
    """(goal, modality, drawn at random) from an interest model over goal * ``modalities`` pairs."""
    choice, random = interest.choose_goal(rng)
    goal, modality = divmod(choice, modalities)
    return goal, modality, random


class Modalities:
    """What several modalities add to a run's state: the models of modalities after the first
    (the first's are the loop state's own), the modality chosen at each iteration and the
    test-set scores of every modality at each evaluation; and the frozen CAEs, one per
    modality, set when the run's inputs are built (not checkpointed)."""

    def __init__(self, names: Sequence[str], more_pairs: list[ModelPair]) -> None:
        if len(more_pairs) != len(names) - 1:
            raise ValueError(f"{len(names)} modalities need {len(names) - 1} more model pairs")
        self.names = tuple(names)
        self.more_pairs = more_pairs
        self.caes: list[CAE] = []
        self.chosen: list[int] = []
        self.scores: list[np.ndarray] = []  # (M, len(EVALUATIONS)) per evaluation

    def codes_of(self, sim: Simulator) -> Callable[[Samples], np.ndarray]:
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
