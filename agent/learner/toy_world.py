"""A toy world where learning-progress choice must pay: the positive control of the interest
model, with no camera and no networks.

``learnable`` goals have an error that falls only when they are practised (``floor + (1 -
floor) * exp(-n / tau)`` after ``n`` attempts with the inverse model's command), the
``flat`` ones an error of 1 whatever is done; each attempt sees its goal's error plus
Gaussian noise of ``noise`` as its PE and as its distance to the goal's code (competence).
A random command (``interest.p_random_command``) lands elsewhere: it sees an error of 1 (plus
noise) and practises nothing. The interest model is the project's own
(agent.learner.interest), driven exactly as the loop drives it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.learner.config import InterestConfig
from agent.learner.goals import GOAL_LEARNABLE, GOAL_UNREACHABLE
from agent.learner.interest import InterestModel


@dataclass(frozen=True)
class ToyWorld:
    """The toy world's shape (see the module's docstring)."""

    learnable: int = 3
    flat: int = 6
    tau: float = 60.0
    floor: float = 0.1
    noise: float = 0.05
    iterations: int = 600


@dataclass(frozen=True)
class ToyOutcome:
    """What one toy run gives."""

    flat_share: float
    """The share of goal choices on the flat goals."""
    flat_share_second_half: float
    """The same over the second half of the run."""
    learnable_error: float
    """The mean final error of the learnable goals (what practising them bought)."""


def run_toy(config: InterestConfig, seed: int, world: ToyWorld = ToyWorld()) -> ToyOutcome:
    """One run of ``world`` with the interest model of ``config``, from ``seed``."""
    goals = world.learnable + world.flat
    model = InterestModel(goals, config)
    model.goal_class = np.array([GOAL_LEARNABLE] * world.learnable + [GOAL_UNREACHABLE] * world.flat)
    streams = np.random.SeedSequence(seed).spawn(3)
    choice_rng, command_rng, noise_rng = (np.random.default_rng(stream) for stream in streams)
    practised = np.zeros(goals)
    code = np.zeros(2)
    chosen = np.empty(world.iterations, np.int64)
    for step in range(world.iterations):
        goal = model.choose_goal(choice_rng).goal
        _, random_command = model.command(code, command_rng)
        error = 1.0
        if not random_command and goal < world.learnable:
            error = world.floor + (1.0 - world.floor) * np.exp(-practised[goal] / world.tau)
            practised[goal] += 1
        pe = abs(error + noise_rng.normal(0.0, world.noise))
        distance = abs(error + noise_rng.normal(0.0, world.noise))
        model.observe(goal, pe, random_command, np.array([distance, 0.0]), code)
        chosen[step] = goal
    flat = chosen >= world.learnable
    final = world.floor + (1.0 - world.floor) * np.exp(-practised[: world.learnable] / world.tau)
    return ToyOutcome(float(flat.mean()), float(flat[world.iterations // 2 :].mean()), float(final.mean()))
