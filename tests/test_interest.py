"""The interest model: learning progress, goal choice, random commands."""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.interest import InterestModel
from agent.runs.config import (
    InterestConfig,
)


def test_learning_progress_formula_with_gain_decay_and_floor():
    paper = InterestModel(3)
    paper.update(0, 0.5)
    assert paper.lp[0] == pytest.approx(np.tanh(0.5))  # previous PE of a goal starts at 0
    paper.update(0, 0.2)
    assert paper.lp[0] == pytest.approx(np.tanh(0.3))
    paper.update(1, 0.4)
    assert paper.lp[0] == pytest.approx(np.tanh(0.3)), "no decay in the paper"

    authors = InterestModel(3, InterestConfig(gain=2.0, decay=0.9, floor=0.01))
    authors.update(0, 0.5)
    authors.update(1, 0.1)
    assert authors.lp[0] == pytest.approx(0.9 * np.tanh(1.0))
    assert authors.lp[1] == pytest.approx(np.tanh(0.2))
    authors.update(2, 0.002)  # tanh(0.004) < floor
    assert authors.lp[2] == 0.0
    for _ in range(60):
        authors.update(2, 0.0)
    assert authors.lp[0] == 0.0, "decayed below the floor"


def test_first_goal_and_all_zero_lp_are_random():
    rng = np.random.default_rng(1)
    model = InterestModel(9, InterestConfig(p_random_goal=0.0))
    assert all(model.choose_goal(rng)[1] for _ in range(50))
    assert len({model.choose_goal(rng)[0] for _ in range(200)}) == 9
    model.update(4, 0.0)  # attempted, but LP still all 0
    assert model.choose_goal(rng)[1]
    model.update(4, 0.7)
    assert model.choose_goal(rng) == (4, False, False)


def test_goal_choice_is_greedy_with_15_percent_random():
    rng = np.random.default_rng(2)
    model = InterestModel(9)
    model.update(3, 0.8)
    draws = [model.choose_goal(rng) for _ in range(10_000)]
    random_share = np.mean([d.random for d in draws])
    assert random_share == pytest.approx(0.15, abs=0.02)
    assert not any(d.fallback for d in draws), "goal 3 has LP > 0: no draw is a fallback"
    greedy = [d.goal for d in draws if not d.random]
    assert set(greedy) == {3}
    uniform = np.bincount([d.goal for d in draws if d.random], minlength=9)
    assert uniform.min() > 0.5 * uniform.mean()


def test_random_commands_noise_and_clamping():
    rng = np.random.default_rng(3)
    model = InterestModel(9)
    predicted = np.array([0.5, 0.99])
    draws = [model.command(predicted, rng) for _ in range(10_000)]
    assert np.mean([r for _, r in draws]) == pytest.approx(0.30, abs=0.02)
    noisy = np.array([c for c, r in draws if not r])
    assert noisy[:, 0].std() == pytest.approx(0.02, rel=0.05)
    assert noisy.max() <= 1.0 and (noisy[:, 1] == 1.0).any(), "clamped to the workspace"
    uniform = np.array([c for c, r in draws if r])
    assert uniform.min() >= 0 and uniform.max() <= 1 and uniform.mean() == pytest.approx(0.5, abs=0.02)
