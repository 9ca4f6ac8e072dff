"""The interest model: learning progress per goal, goal choice, and the motor command.

``LP_g = tanh(gain * p_g)``, ``p_g`` goal g's progress by the rule ``lp_rule`` names
(agent.learner.lp_rules); the paper's is ``p_g = |PE_g(t) - PE_g(t-1)|``, where ``t-1`` is
goal g's previous attempt (``PE_g`` starts at 0). Every update first multiplies all LPs by
``decay``, then writes the attempted goal's new LP, then zeroes LPs below ``floor``.

``mode`` ``lp`` is the paper's interest model, its goal picked from the LPs by ``choice``
(agent.learner.goal_choice); ``random-goal`` and ``babbling`` are the baselines it is measured
against (a uniformly random goal every iteration; a uniformly random command every
iteration); ``oracle`` draws a goal uniformly among the learnable ones only
(:attr:`InterestModel.goal_class` 0), the upper bound of what goal choice can gain.
``regions`` keeps interest per region of the goal space (agent.learner.regions) instead of
per goal, and writes each goal's region's interest as its LP.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from agent.learner.config import InterestConfig
from agent.learner.goal_choice import GOAL_CHOICES
from agent.learner.goals import GOAL_LEARNABLE
from agent.learner.lp_rules import LP_RULES, Attempt
from agent.learner.regions import GoalRegions


class GoalChoice(NamedTuple):
    """A chosen goal and how it was chosen."""

    goal: int
    random: bool
    """Drawn uniformly: an exploration draw, a baseline's or the oracle's draw, or a fallback."""
    fallback: bool
    """Drawn uniformly because no LP could choose (the first goal, or every LP 0)."""


class InterestModel:
    """Per-goal prediction-error history and learning progress, plus the choice rules of
    ``config`` (the run's ``[interest]`` section).

    ``code_scale`` divides PE and competence for the rules that read them (``windowed``,
    ``competence``): the RMS norm of the goal codes (agent.learner.lp_rules.rms_code_norm),
    set by the loop's caller before the run starts or resumes; so is ``goal_class``, each
    goal's class (agent.learner.goals: all learnable until set), which tells the ``oracle``
    mode the goals it may draw; and, in ``regions`` mode, the goals' points
    (:meth:`set_goal_points`).
    """

    def __init__(self, goals: int, config: InterestConfig | None = None, code_scale: float = 1.0) -> None:
        self.goals = goals
        self.config = config or InterestConfig()
        self.rule = LP_RULES[self.config.lp_rule]
        self.code_scale = code_scale
        self.goal_class = np.full(goals, GOAL_LEARNABLE)
        self.last_pe = np.zeros(goals)
        self.lp = np.zeros(goals)
        self.attempts = np.zeros(goals, dtype=np.int64)
        self.window = self._empty_window()
        self.regions: GoalRegions | None = None
        """``regions`` mode: the goal space's regions, from :meth:`set_goal_points`."""

    def set_goal_points(self, points: np.ndarray) -> None:
        """(G, D) where each goal lies in the goal space that ``regions`` mode splits (one
        region until attempts accumulate); other modes do not read them."""
        if len(points) != self.goals:
            raise ValueError(f"{len(points)} goal points given for {self.goals} goals: give one per goal")
        if self.config.mode == "regions":
            config = self.config
            self.regions = GoalRegions(points, self.rule, config.lp_window, config.region_split, config.gain)

    def _goal_regions(self) -> GoalRegions:
        if self.regions is None:
            raise ValueError("interest.mode = 'regions' needs the goals' points: call set_goal_points first")
        return self.regions

    def _empty_window(self) -> np.ndarray:
        """Per goal, the rule's signal of its last ``lp_window`` attempts, oldest first (NaN: none yet)."""
        return np.full((self.goals, self.config.lp_window), np.nan)

    def update(self, goal: int, pe: float, competence: float = 0.0) -> float:
        """Record goal ``goal``'s new prediction error ``pe`` (and ``competence``, which only
        the competence rules read: see :meth:`observe`); returns the rule's signed change."""
        attempt = Attempt(float(self.last_pe[goal] - pe), pe / self.code_scale, competence)
        if self.config.mode == "regions":
            regions = self._goal_regions()
            change = regions.record(goal, attempt)
            self.lp = regions.goal_interest()
        else:
            change = self._update_goal_lp(goal, attempt)
        self.last_pe[goal] = pe
        self.attempts[goal] += 1
        return change

    def _update_goal_lp(self, goal: int, attempt: Attempt) -> float:
        window = self.window[goal]
        window[:-1] = window[1:]
        window[-1] = self.rule.signal(attempt)
        change = float(self.rule.change(attempt, window[~np.isnan(window)]))
        self.lp *= self.config.decay
        self.lp[goal] = np.tanh(self.config.gain * self.rule.progress(change))
        self.lp[self.lp < self.config.floor] = 0.0
        return change

    def observe(
        self, goal: int, pe: float, random_command: bool, seen_code: np.ndarray, goal_code: np.ndarray
    ) -> float:
        """Goal ``goal``'s prediction error after a command, and the code seen at the target
        and the goal's (in the goal's modality): an :meth:`update` with competence
        ``-||seen_code - goal_code|| / code_scale``, unless the command was random and
        ``lp_on_random_command`` is off (the authors' code). Returns the rule's signed
        change, NaN when nothing was updated."""
        if not (self.config.lp_on_random_command or not random_command):
            return float("nan")
        competence = -float(np.linalg.norm(seen_code - goal_code)) / self.code_scale
        return self.update(goal, pe, competence)

    def choose_goal(self, rng: np.random.Generator) -> GoalChoice:
        """A goal by ``choice`` over the LPs, else uniform with probability ``p_random_goal``.

        Also uniform (a fallback) for the very first goal and, unless ``choice`` is
        ``softmax``, whenever every LP is 0; always in ``random-goal`` and ``babbling``
        modes; uniform among the learnable goals in ``oracle`` mode. In ``regions`` mode
        ``choice`` picks a region from the regions' interests (with the same exploration
        and fallbacks), then a goal of it uniformly.
        """
        config = self.config
        if config.mode == "oracle":
            return GoalChoice(int(rng.choice(np.flatnonzero(self.goal_class == GOAL_LEARNABLE))), True, False)
        explore = rng.random() < config.p_random_goal
        if explore or config.mode not in ("lp", "regions"):
            return GoalChoice(int(rng.integers(self.goals)), True, False)
        interest = self._goal_regions().interest if config.mode == "regions" else self.lp
        if not self.attempts.any() or (config.choice != "softmax" and not interest.any()):
            return GoalChoice(int(rng.integers(self.goals)), True, True)
        chosen = GOAL_CHOICES[config.choice](interest, rng, config.temperature)
        if config.mode == "regions":
            chosen = int(rng.choice(self._goal_regions().goals_in(chosen)))
        return GoalChoice(chosen, False, False)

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
        regions = self.regions.state_dict() if self.regions is not None else {}
        return {
            "last_pe": self.last_pe.copy(),
            "lp": self.lp.copy(),
            "attempts": self.attempts.copy(),
            "window": self.window.copy(),
        } | regions

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` (in ``regions`` mode, after :meth:`set_goal_points`); a
        checkpoint from before the windows (the paper's rule alone) starts them empty."""
        self.last_pe, self.lp, self.attempts = (np.array(state[k]) for k in ("last_pe", "lp", "attempts"))
        self.window = np.array(state["window"]) if "window" in state else self._empty_window()
        if self.config.mode == "regions":
            self._goal_regions().load_state_dict(state)


def choose_goal_and_modality(
    interest: InterestModel, rng: np.random.Generator, modalities: int
) -> tuple[int, int, GoalChoice]:
    """(goal, modality, the choice) from an interest model over goal * ``modalities`` pairs."""
    choice = interest.choose_goal(rng)
    goal, modality = divmod(choice.goal, modalities)
    return goal, modality, choice
