"""The interest model: learning progress per goal, goal choice, and the motor command.

``LP_g = tanh(gain * |PE_g(t) - PE_g(t-1)|)``, where ``t-1`` is goal g's previous attempt
(``PE_g`` starts at 0). Every update first multiplies all LPs by ``decay``, then writes
the attempted goal's new LP, then zeroes LPs below ``floor``.

``mode`` ``lp`` is the paper's interest model; ``random-goal`` and ``babbling`` are the
baselines it is measured against (a uniformly random goal every iteration; a uniformly
random command every iteration).
"""

from __future__ import annotations

import numpy as np

from agent.learner.config import InterestConfig


class InterestModel:
    """Per-goal prediction-error history and learning progress, plus the choice rules of
    ``config`` (the run's ``[interest]`` section)."""

    def __init__(self, goals: int, config: InterestConfig | None = None) -> None:
        self.goals = goals
        self.config = config or InterestConfig()
        self.last_pe = np.zeros(goals)
        self.lp = np.zeros(goals)
        self.attempts = np.zeros(goals, dtype=np.int64)

    def update(self, goal: int, pe: float) -> None:
        """Record goal ``goal``'s new prediction error ``pe``."""
        self.lp *= self.config.decay
        self.lp[goal] = np.tanh(self.config.gain * abs(pe - self.last_pe[goal]))
        self.lp[self.lp < self.config.floor] = 0.0
        self.last_pe[goal] = pe
        self.attempts[goal] += 1

    def observe(self, goal: int, pe: float, random_command: bool) -> None:
        """Goal ``goal``'s prediction error after a command: an :meth:`update`, unless the
        command was random and ``lp_on_random_command`` is off (the authors' code)."""
        if self.config.lp_on_random_command or not random_command:
            self.update(goal, pe)

    def choose_goal(self, rng: np.random.Generator) -> tuple[int, bool]:
        """(goal, drawn at random): max LP, else uniform with probability ``p_random_goal``.

        Also uniform for the very first goal, whenever every LP is 0, and always unless
        ``mode`` is ``lp``.
        """
        explore = rng.random() < self.config.p_random_goal
        if explore or self.config.mode != "lp" or not self.attempts.any() or not self.lp.any():
            return int(rng.integers(self.goals)), True
        return int(np.argmax(self.lp)), False

    def command(
        self, predicted: np.ndarray, rng: np.random.Generator, force_random: bool = False
    ) -> tuple[np.ndarray, bool]:
        """(normalised command in [0, 1]^2, drawn at random) from the inverse model's prediction.

        With probability ``p_random_command`` (always in ``babbling`` mode or when
        ``force_random``) a uniform command replaces it; otherwise Gaussian noise of
        ``noise_sigma`` is added and the result is clamped.
        """
        config = self.config
        if force_random or config.mode == "babbling" or rng.random() < config.p_random_command:
            return rng.random(2), True
        noisy = predicted + rng.normal(0.0, config.noise_sigma, 2) if config.noise_sigma > 0 else predicted
        return np.clip(noisy, 0.0, 1.0), False

    def state_dict(self) -> dict:
        return {"last_pe": self.last_pe.copy(), "lp": self.lp.copy(), "attempts": self.attempts.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.last_pe, self.lp, self.attempts = (np.array(state[k]) for k in ("last_pe", "lp", "attempts"))


def choose_goal_and_modality(
    interest: InterestModel, rng: np.random.Generator, modalities: int
) -> tuple[int, int, bool]:
    """(goal, modality, drawn at random) from an interest model over goal * ``modalities`` pairs."""
    choice, random = interest.choose_goal(rng)
    goal, modality = divmod(choice, modalities)
    return goal, modality, random
