"""The interest model's positive control (agent.learner.toy_world), the goal-choice options
and the interest diagnostics, each against hand-computed values."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agent.learner.config import InterestConfig
from agent.learner.goals import GOAL_LEARNABLE, GOAL_UNREACHABLE
from agent.learner.interest import InterestModel
from agent.learner.interest_diagnostics import interest_diagnostics
from agent.learner.toy_world import MANY_GOALS, REGION_ESTIMATOR, ToyWorld, run_toy
from agent.runs.sweep import DEFAULT_SWEEP, load_sweep, plan

SEEDS = range(12)
CONTROL_ESTIMATOR = InterestConfig(lp_rule="competence", lp_window=30, lp_on_random_command=False)


def _flat_share(config: InterestConfig, world: ToyWorld | None = None, seeds: range = SEEDS) -> float:
    return float(np.mean([run_toy(config, seed, world or ToyWorld()).flat_share for seed in seeds]))


def test_the_chosen_estimator_cuts_the_flat_goals_share_by_at_least_0_2_against_a_random_goal():
    random_share = _flat_share(InterestConfig(mode="random-goal"))
    assert random_share == pytest.approx(6 / 9, abs=0.02)
    assert _flat_share(CONTROL_ESTIMATOR) <= random_share - 0.2
    errors = [run_toy(config, seed).learnable_error for config in (CONTROL_ESTIMATOR,) for seed in SEEDS]
    random_errors = [run_toy(InterestConfig(mode="random-goal"), seed).learnable_error for seed in SEEDS]
    assert np.mean(errors) < 0.7 * np.mean(random_errors), "practising the learnable goals pays"


def test_the_default_estimator_fails_the_control():
    assert _flat_share(InterestConfig()) > _flat_share(InterestConfig(mode="random-goal")) - 0.2


def test_among_200_goals_the_region_estimator_cuts_the_flat_share_by_0_2_and_the_paper_rule_does_not():
    seeds = range(10)
    random_share = _flat_share(InterestConfig(mode="random-goal"), MANY_GOALS, seeds)
    assert random_share == pytest.approx(0.5, abs=0.02)
    assert _flat_share(REGION_ESTIMATOR, MANY_GOALS, seeds) <= random_share - 0.2
    assert _flat_share(InterestConfig(), MANY_GOALS, seeds) > random_share - 0.2


def test_the_oracle_never_picks_a_goal_that_is_not_learnable():
    assert _flat_share(InterestConfig(mode="oracle")) == 0.0
    model = InterestModel(4, InterestConfig(mode="oracle"))
    model.goal_class = np.array([GOAL_UNREACHABLE, GOAL_LEARNABLE, GOAL_UNREACHABLE, GOAL_LEARNABLE])
    rng = np.random.default_rng(0)
    draws = np.bincount([model.choose_goal(rng).goal for _ in range(2000)], minlength=4)
    assert draws[[0, 2]].sum() == 0 and abs(draws[1] - draws[3]) < 200


def test_the_curiosity_control_sweep_runs_the_estimator_the_control_test_checks():
    arms = load_sweep(DEFAULT_SWEEP.parent / "curiosity-control.toml").grid["arm"]
    assert {
        "interest.mode": "lp",
        "interest.lp_rule": CONTROL_ESTIMATOR.lp_rule,
        "interest.lp_window": CONTROL_ESTIMATOR.lp_window,
        "interest.lp_on_random_command": CONTROL_ESTIMATOR.lp_on_random_command,
    } in arms


def test_the_regions_sweep_runs_the_region_estimator_the_control_test_checks(tmp_path):
    spec = load_sweep(DEFAULT_SWEEP.parent / "curiosity-regions.toml")
    interests = [run.config.interest for run in plan(spec, tmp_path) if run.config.interest.mode == "regions"]
    assert interests[:2] == [REGION_ESTIMATOR, replace(REGION_ESTIMATOR, lp_rule="competence")]
    assert {run.config.goals.total for run in plan(spec, tmp_path)} == {400}


def test_proportional_and_softmax_choice_draw_with_their_probabilities():
    lp = np.array([0.1, 0.3, 0.0, 0.6])
    rng = np.random.default_rng(1)
    for choice, expected in (
        ("proportional", lp / lp.sum()),
        ("softmax", np.exp(lp / 0.2) / np.exp(lp / 0.2).sum()),
    ):
        model = InterestModel(4, InterestConfig(choice=choice, temperature=0.2, p_random_goal=0.0))
        model.lp, model.attempts[:] = lp.copy(), 1
        draws = [model.choose_goal(rng) for _ in range(20_000)]
        assert not any(d.random or d.fallback for d in draws)
        shares = np.bincount([d.goal for d in draws], minlength=4) / len(draws)
        np.testing.assert_allclose(shares, expected, atol=0.012)


def test_every_lp_zero_falls_back_to_a_uniform_draw_except_under_softmax():
    rng = np.random.default_rng(2)
    for choice in ("argmax", "proportional"):
        model = InterestModel(3, InterestConfig(choice=choice, p_random_goal=0.0))
        model.attempts[:] = 1
        assert all(d.fallback and d.random for d in (model.choose_goal(rng) for _ in range(20)))
    softmax = InterestModel(3, InterestConfig(choice="softmax", p_random_goal=0.0))
    softmax.attempts[:] = 1
    draws = [softmax.choose_goal(rng) for _ in range(3000)]
    assert not any(d.fallback for d in draws) and len({d.goal for d in draws}) == 3


def test_absolute_competence_progress_counts_a_fall_in_competence():
    seen_code, goal_code = np.array([1.0, 0.0]), np.zeros(2)
    clipped = InterestModel(1, InterestConfig(lp_rule="competence", lp_window=4))
    absolute = InterestModel(1, InterestConfig(lp_rule="competence-abs", lp_window=4))
    # competences -0.5, -1.0, -1.5, -2.0: newer half -1.75, older -0.75, a change of -1
    for distance in (0.5, 1.0, 1.5, 2.0):
        changes = [m.observe(0, 0.3, False, distance * seen_code, goal_code) for m in (clipped, absolute)]
    assert changes == [pytest.approx(-1.0), pytest.approx(-1.0)]
    assert clipped.lp[0] == 0.0 and absolute.lp[0] == pytest.approx(np.tanh(1.0))
    assert not np.isnan(clipped.observe(0, 0.3, True, seen_code, goal_code)), "updated after a random command"
    skipping = InterestModel(1, InterestConfig(lp_rule="competence", lp_on_random_command=False))
    assert np.isnan(skipping.observe(0, 0.3, True, seen_code, goal_code))


def test_a_choice_or_temperature_out_of_range_is_refused_naming_the_key():
    with pytest.raises(
        ValueError, match=r"interest\.choice = 'best'; choose one of argmax, proportional, softmax"
    ):
        InterestConfig(choice="best")
    with pytest.raises(ValueError, match=r"interest\.temperature = 0"):
        InterestConfig(temperature=0)
    with pytest.raises(
        ValueError, match=r"interest\.mode = 'god'; choose one of lp, random-goal, babbling, oracle"
    ):
        InterestConfig(mode="god")


def test_interest_diagnostics_by_hand_on_a_constructed_run():
    goal_class = np.array([GOAL_LEARNABLE, GOAL_UNREACHABLE, GOAL_UNREACHABLE])
    arrays = {
        "it_goal": np.array([0, 1, 0, 2]),
        "it_lp": np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.4, 0.2, 0.0], [0.6, 0.2, 0.0]]),
        "it_lp_change": np.array([0.1, -0.2, 0.3, np.nan]),
        "it_goal_random": np.array([True, False, False, True]),
        "it_goal_fallback": np.array([True, False, False, False]),
    }
    diagnostics = interest_diagnostics(arrays, goal_class)
    learnable, unreachable = diagnostics["by_class"]["learnable"], diagnostics["by_class"]["unreachable"]
    assert learnable["goals"] == 1 and unreachable["goals"] == 2
    assert learnable["choice_share"] == 0.5 and unreachable["choice_share"] == 0.5
    assert learnable["lp_positive"] == 0.75 and unreachable["lp_positive"] == 2 / 8
    assert learnable["mean_lp"] == pytest.approx(1.4 / 4) and unreachable["mean_lp"] == pytest.approx(0.4 / 8)
    # learnable changes 0.1 and 0.3: mean 0.2, sd 0.1414, se 0.1, snr 2
    assert learnable["change_mean"] == pytest.approx(0.2) and learnable["change_snr"] == pytest.approx(2.0)
    assert unreachable["change_mean"] == pytest.approx(-0.2) and unreachable["change_snr"] is None
    assert diagnostics["uniform_fallback_share"] == 0.25 and diagnostics["random_choice_share"] == 0.5
