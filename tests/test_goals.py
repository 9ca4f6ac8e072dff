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


def test_a_map_node_moves_toward_the_code_shown_and_its_neighbours_less():
    from agent.learner.som import SelfOrganisingMap

    som = SelfOrganisingMap(np.zeros((9, 2)))
    som.weights[0] = [0.1, 0.0]  # node 0 (grid corner) wins for codes near +x
    before = som.weights.copy()
    som.present(np.array([[1.0, 0.0]]), rate=0.5, radius=1.0)
    moved = np.linalg.norm(som.weights - before, axis=1)
    assert som.weights[0, 0] == pytest.approx(0.1 + 0.5 * 0.9)
    assert moved[0] > moved[1] > moved[4] > moved[8] > 0  # corner, edge neighbour, centre, far corner
    with pytest.raises(ValueError, match="square number"):
        SelfOrganisingMap(np.zeros((8, 2)))


def test_online_goals_follow_the_codes_seen_and_slow_down_over_the_run():
    from agent.learner.moving_goals import OnlineGoals

    rng = np.random.default_rng(0)
    goals = OnlineGoals(rng.normal(size=(9, 32)), rate=0.05, radius=1.0, iterations=100)
    seen = rng.normal(loc=3.0, size=(40, 32))
    start = np.linalg.norm(goals.codes.mean(0) - seen.mean(0))
    early = goals.codes.copy()
    goals.observe(seen, iteration=0)
    early_step = np.abs(goals.codes - early).sum()
    for iteration in range(1, 99):
        goals.observe(seen, iteration)
    late = goals.codes.copy()
    goals.observe(seen, iteration=99)
    assert np.abs(goals.codes - late).sum() < early_step  # the rate has fallen
    assert np.linalg.norm(goals.codes.mean(0) - seen.mean(0)) < 0.5 * start
    restored = OnlineGoals(np.zeros((9, 32)), rate=0.05, radius=1.0, iterations=100)
    restored.load_state_dict(goals.state_dict())
    np.testing.assert_array_equal(restored.codes, goals.codes)


def test_som_goal_counts_must_be_square():
    from agent.runs.config import RunConfig, with_overrides

    with pytest.raises(ValueError, match=r"goals.count = 8: .*square number"):
        with_overrides(RunConfig(), {"goals.strategy": "som-online", "goals.count": 8})
