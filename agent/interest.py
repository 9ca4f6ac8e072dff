"""The interest model: learning progress per goal, goal choice, and the motor command.

``LP_g = tanh(gain * |PE_g(t) - PE_g(t-1)|)``, where ``t-1`` is goal g's previous attempt
(``PE_g`` starts at 0). Every update first multiplies all LPs by ``decay``, then writes
the attempted goal's new LP, then zeroes LPs below ``floor``.

``mode`` ``lp`` is the paper's interest model; ``random-goal`` and ``babbling`` are the
baselines it is measured against (a uniformly random goal every iteration; a uniformly
random command every iteration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class InterestModel:
    """Per-goal prediction-error history and learning progress, plus the choice rules."""

    goals: int
    gain: float = 1.0
    decay: float = 1.0
    floor: float = 0.0
    p_random_goal: float = 0.15
    p_random_command: float = 0.30
    noise_sigma: float = 0.02
    mode: str = "lp"

    def __post_init__(self) -> None:
        self.last_pe = np.zeros(self.goals)
        self.lp = np.zeros(self.goals)
        self.attempts = np.zeros(self.goals, dtype=np.int64)

    def update(self, goal: int, pe: float) -> None:
        """Record goal ``goal``'s new prediction error ``pe``."""
        self.lp *= self.decay
        self.lp[goal] = np.tanh(self.gain * abs(pe - self.last_pe[goal]))
        self.lp[self.lp < self.floor] = 0.0
        self.last_pe[goal] = pe
        self.attempts[goal] += 1

    def choose_goal(self, rng: np.random.Generator) -> tuple[int, bool]:
        """(goal, drawn at random): max LP, else uniform with probability ``p_random_goal``.

        Also uniform for the very first goal, whenever every LP is 0, and always unless
        ``mode`` is ``lp``.
        """
        explore = rng.random() < self.p_random_goal
        if explore or self.mode != "lp" or not self.attempts.any() or not self.lp.any():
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
        if force_random or self.mode == "babbling" or rng.random() < self.p_random_command:
            return rng.random(2), True
        noisy = predicted + rng.normal(0.0, self.noise_sigma, 2) if self.noise_sigma > 0 else predicted
        return np.clip(noisy, 0.0, 1.0), False

    def state_dict(self) -> dict:
        return {"last_pe": self.last_pe.copy(), "lp": self.lp.copy(), "attempts": self.attempts.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.last_pe, self.lp, self.attempts = (np.array(state[k]) for k in ("last_pe", "lp", "attempts"))
