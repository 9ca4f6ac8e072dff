"""A toy world where learning-progress choice must pay: the positive control of the interest
model, with no camera and no networks.

``learnable`` goals have an error that falls only when they are practised (``floor + (1 -
floor) * exp(-n / tau)`` after ``n`` attempts with the inverse model's command), the
``flat`` ones an error of 1 whatever is done; each attempt sees its goal's error plus
Gaussian noise of ``noise`` as its PE and as its distance to the goal's code (competence).
A random command (``interest.p_random_command``) lands elsewhere: it sees an error of 1 (plus
noise) and practises nothing. The interest model is the project's own
(agent.learner.interest), driven exactly as the loop drives it.

The goals lie in a 2-D goal space, the unit square, which ``regions`` mode splits
(agent.learner.regions): the flat goals in two diagonal quadrants, the learnable ones in the
other two (alternating between a class's two quadrants, uniform inside each), so that no
single cut separates them. :data:`MANY_GOALS` is a world of hundreds of goals, where a
random goal attempts each only a few times.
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


MANY_GOALS = ToyWorld(learnable=100, flat=100, tau=10.0, iterations=1500)
"""100 learnable and 100 flat goals, each learnable one mastered in a few tens of attempts: a
random goal attempts each about 7 times in the run."""


REGION_ESTIMATOR = InterestConfig(
    mode="regions",
    lp_rule="competence-abs",
    lp_window=30,
    region_split=60,
    choice="proportional",
    lp_on_random_command=False,
)
"""The region estimator (SAGG-RIAC: absolute competence progress, proportional choice) that
the control of :data:`MANY_GOALS` checks (tests/test_interest_control.py)."""


def goal_points(world: ToyWorld, rng: np.random.Generator) -> np.ndarray:
    """(goals, 2) the goals' places in the unit square (see the module's docstring), the
    learnable goals first."""
    learnable_quadrants, flat_quadrants = (
        np.array([[0.0, 0.5], [0.5, 0.0]]),
        np.array([[0.0, 0.0], [0.5, 0.5]]),
    )
    corners = [learnable_quadrants[i % 2] for i in range(world.learnable)]
    corners += [flat_quadrants[i % 2] for i in range(world.flat)]
    return np.array(corners) + 0.5 * rng.random((len(corners), 2))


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
    streams = np.random.SeedSequence(seed).spawn(4)
    choice_rng, command_rng, noise_rng, layout_rng = (np.random.default_rng(stream) for stream in streams)
    model.set_goal_points(goal_points(world, layout_rng))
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
