"""The goal strategies."""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.goals import choose_goals
from agent.networks.cae import LATENT_SIZE


@pytest.mark.parametrize("strategy", ["dataset", "kmeans", "som"])
def test_goal_strategies_give_nine_distinct_images(strategy):
    codes = np.random.default_rng(4).normal(size=(200, LATENT_SIZE))
    goals = choose_goals(codes, 9, strategy, np.random.default_rng(5))
    assert len(set(goals.tolist())) == 9 and goals.max() < 200
    again = choose_goals(codes, 9, strategy, np.random.default_rng(5))
    np.testing.assert_array_equal(goals, again)
