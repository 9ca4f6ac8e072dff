"""Region-based interest (agent.learner.regions, ``interest.mode = "regions"``): the split
rule, the regions' interest and the choice, each against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.config import GoalsConfig, InterestConfig
from agent.learner.interest import InterestModel
from agent.learner.lp_rules import LP_RULES, Attempt
from agent.learner.regions import GoalRegions
from agent.runs.config import RunConfig, with_overrides

LINE = np.array([[0.0, 0.0], [1.0, 0.1], [2.0, 0.0], [3.0, 0.1]])  # widest along x


def _competence(value: float) -> Attempt:
    return Attempt(pe_drop=0.0, scaled_pe=0.0, competence=value)


def _regions(points: np.ndarray, split_above: int = 4, rule: str = "competence-abs") -> GoalRegions:
    return GoalRegions(points, LP_RULES[rule], window=4, split_above=split_above, gain=1.0)


def test_a_region_splits_at_the_cut_of_highest_sagg_riac_quality():
    regions = _regions(LINE)
    for goal, competence in ((0, -1.0), (2, -1.0), (1, -1.0), (3, -0.5)):
        regions.record(goal, _competence(competence))
    assert regions.count == 1 and regions.attempts_in(0) == 4
    # The fifth attempt makes 5 > 4. Cuts at x 0.5, 1.5, 2.5; quality n1 * n2 * |I1 - I2|:
    #   0.5: {0} [-1] I 0 | {1,2,3} [-1,-1,-0.5,0]: newer -0.25, older -1, I tanh(0.75): 4 tanh(0.75) = 2.54
    #   1.5: {0,1} [-1,-1] I 0 | {2,3} [-1,-0.5,0]: newer 0, older -1, I tanh(1): 6 tanh(1) = 4.57
    #   2.5: {0,1,2} [-1,-1,-1,0]: newer -0.5, older -1, I tanh(0.5) | {3} [-0.5] I 0: 4 tanh(0.5) = 1.85
    change = regions.record(2, _competence(0.0))
    assert regions.count == 2
    np.testing.assert_array_equal(regions.region_of, [0, 0, 1, 1])
    np.testing.assert_allclose(regions.interest, [0.0, np.tanh(1.0)])
    assert change == pytest.approx(1.0), "the change of the attempted goal's new region"
    assert [regions.attempts_in(r) for r in (0, 1)] == [2, 3]
    np.testing.assert_allclose(regions.goal_interest(), [0.0, 0.0, np.tanh(1.0), np.tanh(1.0)])


def test_without_any_difference_of_interest_the_cut_nearest_the_median_is_taken():
    points = np.array([[0.0], [1.0], [2.0], [4.0], [8.0]])  # median 2: cuts 0.5, 1.5, 3, 6 -> 1.5
    regions = _regions(points)
    for goal in (0, 1, 2, 3, 4):
        regions.record(goal, _competence(-1.0))
    np.testing.assert_array_equal(regions.region_of, [0, 0, 1, 1, 1])
    np.testing.assert_array_equal(regions.interest, [0.0, 0.0])


def test_the_split_is_along_the_widest_axis_and_a_single_point_never_splits():
    tall = _regions(LINE[:, ::-1] * [1.0, 0.1])  # x spans 0.1, y spans 0.3
    for goal in (0, 1, 2, 3, 0):
        tall.record(goal, _competence(-1.0))
    assert tall.count == 2
    np.testing.assert_array_equal(tall.region_of, [0, 0, 1, 1])  # cut at y 0.15, the median
    same = _regions(np.zeros((3, 2)))
    for _ in range(20):
        same.record(1, _competence(-1.0))
    assert same.count == 1 and same.attempts_in(0) == 20


def test_a_regions_interest_reads_its_last_window_of_attempts_by_the_rule():
    regions = _regions(LINE, split_above=100)
    # competences -5 (left out of the window of 4), then -1, -1, -2, -2: newer half -2, older -1
    changes = [
        regions.record(goal, _competence(c))
        for goal, c in ((0, -5.0), (0, -1.0), (1, -1.0), (2, -2.0), (3, -2.0))
    ]
    assert changes[-1] == pytest.approx(-1.0)
    assert regions.interest[0] == pytest.approx(np.tanh(1.0)), "absolute: a fall counts (SAGG-RIAC)"
    clipped = _regions(LINE, split_above=100, rule="competence")
    for goal, c in ((0, -1.0), (1, -1.0), (2, -2.0), (3, -2.0)):
        clipped.record(goal, _competence(c))
    assert clipped.interest[0] == 0.0


def _split_model(p_random_goal: float) -> InterestModel:
    config = InterestConfig(
        mode="regions",
        lp_rule="competence-abs",
        lp_window=4,
        region_split=4,
        choice="proportional",
        p_random_goal=p_random_goal,
    )
    model = InterestModel(4, config)
    model.set_goal_points(LINE)
    for goal, competence in ((0, -1.0), (2, -1.0), (1, -1.0), (3, -0.5), (2, 0.0)):
        model.update(goal, 0.5, competence)
    return model


def test_the_model_writes_each_goals_region_interest_as_its_lp_and_chooses_by_region():
    model = _split_model(p_random_goal=0.2)
    np.testing.assert_allclose(model.lp, [0.0, 0.0, np.tanh(1.0), np.tanh(1.0)])
    assert model.regions is not None
    model.regions.interest = np.array([0.2, 0.6])
    rng = np.random.default_rng(3)
    draws = [model.choose_goal(rng) for _ in range(10_000)]
    # P(goal in region 0) = 0.8 * 0.2 / 0.8 / 2 + 0.2 / 4 = 0.15; region 1: 0.8 * 0.6 / 0.8 / 2 + 0.05 = 0.35
    shares = np.bincount([d.goal for d in draws], minlength=4) / len(draws)
    np.testing.assert_allclose(shares, [0.15, 0.15, 0.35, 0.35], atol=0.015)
    assert np.mean([d.random for d in draws]) == pytest.approx(0.2, abs=0.015)
    assert not any(d.fallback for d in draws)


def test_every_region_interest_zero_falls_back_to_a_uniform_goal():
    model = _split_model(p_random_goal=0.0)
    assert model.regions is not None
    model.regions.interest[:] = 0.0
    draws = [model.choose_goal(np.random.default_rng(4)) for _ in range(10)]
    assert all(d.fallback and d.random for d in draws)


def test_the_regions_survive_a_checkpoint():
    model = _split_model(p_random_goal=0.2)
    restored = InterestModel(4, model.config)
    restored.set_goal_points(LINE)
    restored.load_state_dict(model.state_dict())
    for m in (model, restored):
        m.update(3, 0.4, -0.2)
    assert restored.regions is not None and model.regions is not None
    np.testing.assert_array_equal(restored.regions.region_of, model.regions.region_of)
    np.testing.assert_allclose(restored.regions.interest, model.regions.interest)
    first, second = (
        [m.choose_goal(np.random.default_rng(5)).goal for _ in range(50)] for m in (model, restored)
    )
    assert first == second


def test_regions_mode_without_goal_points_or_with_the_wrong_count_is_refused():
    model = InterestModel(4, InterestConfig(mode="regions", lp_rule="competence-abs"))
    with pytest.raises(ValueError, match="needs the goals' points: call set_goal_points first"):
        model.update(0, 0.5, -1.0)
    with pytest.raises(ValueError, match="3 goal points given for 4 goals"):
        model.set_goal_points(LINE[:3])


def test_bad_region_settings_are_refused_naming_the_key_and_the_fix():
    with pytest.raises(ValueError, match=r"interest\.lp_rule = 'paper' reads only .*'competence-abs'"):
        InterestConfig(mode="regions")
    with pytest.raises(ValueError, match=r"interest\.decay = 0\.9 .* leave interest\.decay = 1"):
        InterestConfig(mode="regions", lp_rule="competence-abs", decay=0.9)
    with pytest.raises(ValueError, match=r"interest\.region_split = 1"):
        InterestConfig(mode="regions", lp_rule="competence-abs", region_split=1)
    assert GoalsConfig(count=400, unreachable=400).total == 800
    with pytest.raises(
        ValueError, match=r"goals\.count = 2000.* or hundreds with interest\.mode = 'regions'"
    ):
        GoalsConfig(count=2000)
    with pytest.raises(ValueError, match=r"interest\.mode = 'regions' splits .*choose gray or depth"):
        with_overrides(
            RunConfig(),
            {"interest.mode": "regions", "interest.lp_rule": "competence-abs", "modality.use": "gray+depth"},
        )
