"""Learning-progress rules (interest.lp_rule): each against hand-computed values, competence
progress leaving a goal that cannot be reached, bad values, and state round trips."""

from __future__ import annotations

import numpy as np
import pytest

from agent.checkpoint import load_checkpoint, save_torch
from agent.learner.interest import InterestModel
from agent.learner.lp_rules import LP_RULES, half_change, rms_code_norm, window_slope
from agent.runs.config import InterestConfig, RunConfig, with_overrides

GOAL_CODE = np.random.default_rng(5).normal(size=32)


def _seen(distance: float) -> np.ndarray:
    """A code ``distance`` away from :data:`GOAL_CODE`."""
    return GOAL_CODE + distance * np.eye(32)[3]


def test_the_paper_rule_is_the_formula_bit_for_bit_with_gain_decay_and_floor():
    pes = np.random.default_rng(0).random(200)
    goals = np.random.default_rng(1).integers(3, size=200)
    for config in (InterestConfig(), InterestConfig(gain=2.0, decay=0.9, floor=0.01)):
        model, lp, last = InterestModel(3, config, code_scale=7.0), np.zeros(3), np.zeros(3)
        for goal, pe in zip(goals, pes, strict=True):
            model.observe(int(goal), float(pe), False, _seen(pe), GOAL_CODE)
            lp *= config.decay
            lp[goal] = np.tanh(config.gain * abs(float(pe) - last[goal]))
            lp[lp < config.floor] = 0.0
            last[goal] = pe
            assert np.array_equal(model.lp, lp), "the paper's rule reads neither codes nor code scale"


def test_windowed_lp_is_the_negative_slope_of_scaled_pe_over_the_window():
    model = InterestModel(2, InterestConfig(lp_rule="windowed", lp_window=4), code_scale=2.0)
    # scaled PE 0.5, 0.3, 0.2, 0.2, 0.1 (the window then drops 0.5), then 0.3 (a rise)
    expected = [0.0, 0.2, 0.15, 0.1, 0.06, 0.0]
    for pe, progress in zip([1.0, 0.6, 0.4, 0.4, 0.2, 0.6], expected, strict=True):
        model.observe(0, pe, False, _seen(9.0), GOAL_CODE)
        assert model.lp[0] == pytest.approx(np.tanh(progress), abs=1e-12)
    assert model.lp[1] == 0.0
    assert window_slope(np.array([0.2, 0.2, 0.1, 0.3])) == pytest.approx(0.02)
    assert window_slope(np.array([4.0])) == 0.0


def test_competence_lp_is_the_rise_of_mean_competence_from_the_older_to_the_newer_half():
    config = InterestConfig(lp_rule="competence", lp_window=4, gain=2.0)
    model = InterestModel(2, config, code_scale=2.0)
    # competence -1, -0.5, -0.4, -0.2, -0.2 (the window then drops -1), then -1 (a fall)
    expected = [0.0, 0.5, 0.6, 0.45, 0.25, 0.0]
    for distance, progress in zip([2.0, 1.0, 0.8, 0.4, 0.4, 2.0], expected, strict=True):
        model.observe(0, 0.5, False, _seen(distance), GOAL_CODE)  # PE is not read
        assert model.lp[0] == pytest.approx(np.tanh(2.0 * progress), abs=1e-12)
    assert half_change(np.array([-1.0, 5.0, -0.4])) == pytest.approx(0.6), "the middle one left out"


def test_random_commands_update_no_window_when_the_authors_rule_skips_them():
    model = InterestModel(1, InterestConfig(lp_rule="competence", lp_on_random_command=False))
    model.observe(0, 1.0, True, _seen(2.0), GOAL_CODE)
    assert np.isnan(model.window).all() and model.attempts[0] == 0


def _choose(rule: str, steps: int = 400) -> tuple[float, bool]:
    """Share of goal 1 among ``steps`` choices between goal 0, which the models learn to reach
    (competence rising then saturating, PE falling with noise), and goal 1, which they cannot
    (competence constant and low, PE noisy around a constant with large jumps); and whether
    every choice of goal 1 was a random one."""
    model = InterestModel(2, InterestConfig(lp_rule=rule), code_scale=2.0)
    rng, noise = np.random.default_rng(0), np.random.default_rng(1)
    chosen = []
    for _ in range(steps):
        goal, random, _ = model.choose_goal(rng)
        k = model.attempts[goal]
        if goal == 0:
            distance, pe = 0.2 + 2.0 * np.exp(-k / 40), 0.1 + np.exp(-k / 40) + noise.normal(0, 0.02)
        else:
            distance, pe = 2.5, 1.0 + noise.normal(0, 0.1) + (0.8 if noise.random() < 0.3 else 0.0)
        model.observe(goal, float(pe), False, _seen(distance), GOAL_CODE)
        chosen.append((goal, random))
    share = np.mean([goal == 1 for goal, _ in chosen])
    return float(share), all(random for goal, random in chosen if goal == 1)


def test_competence_progress_leaves_a_goal_that_cannot_be_reached_which_the_paper_rule_keeps():
    paper_share, _ = _choose("paper")
    competence_share, only_random = _choose("competence")
    windowed_share, _ = _choose("windowed")
    assert paper_share > 0.6, "tanh(|dPE|) follows the noise of the unreachable goal"
    assert competence_share < 0.15 and only_random, "reached only by p_random_goal's draws"
    assert competence_share < windowed_share < paper_share


def test_an_unknown_rule_or_a_window_below_2_is_refused_naming_the_key():
    refused = r"interest\.lp_rule = 'slope'; choose one of paper, windowed, competence, competence-abs"
    with pytest.raises(ValueError, match=refused):
        with_overrides(RunConfig(), {"interest.lp_rule": "slope"})
    with pytest.raises(ValueError, match=r"interest\.lp_window = 1 is out of range; it must be >= 2"):
        InterestConfig(lp_window=1)
    assert list(LP_RULES) == ["paper", "windowed", "competence", "competence-abs"]


@pytest.mark.parametrize("rule", list(LP_RULES))
def test_each_rule_resumes_exactly_from_its_checkpointed_state(rule: str, tmp_path):
    config = InterestConfig(lp_rule=rule, lp_window=5, decay=0.9)
    inputs = np.random.default_rng(2).random((40, 3))
    whole, resumed = InterestModel(3, config, code_scale=1.5), InterestModel(3, config, code_scale=1.5)
    path, kind = tmp_path / "checkpoint.pt", "lettuce-agent-run"
    for step, (goal, pe, distance) in enumerate(inputs):
        if step == 20:
            save_torch(path, {"format": kind, "interest": whole.state_dict()})
            resumed.load_state_dict(load_checkpoint(path, kind, "`lettuce-agent run`")["interest"])
        for model in (whole, resumed) if step >= 20 else (whole,):
            model.observe(int(goal * 3), float(pe), False, _seen(distance), GOAL_CODE)
    assert np.array_equal(whole.lp, resumed.lp) and whole.lp.any()
    for key, value in whole.state_dict().items():
        np.testing.assert_array_equal(resumed.state_dict()[key], value)


def test_a_checkpoint_from_before_the_windows_resumes_the_paper_rule_exactly():
    whole, resumed = InterestModel(2), InterestModel(2)
    for pe in (0.5, 0.2, 0.9):
        whole.update(0, pe)
    old = {k: v for k, v in whole.state_dict().items() if k != "window"}
    resumed.load_state_dict(old)
    for model in (whole, resumed):
        model.update(0, 0.4)
        model.update(1, 0.3)
    assert np.array_equal(whole.lp, resumed.lp)
    assert np.isnan(resumed.window[0, :-1]).all(), "the windows start empty"


def test_the_code_scale_is_the_rms_norm_of_one_code_per_goal_and_modality():
    codes = np.zeros((2, 64))
    codes[0, :32], codes[1, 32] = 3.0 / np.sqrt(32), 1.0  # norms 3, 0 and 0, 1
    assert rms_code_norm(codes, modalities=2) == pytest.approx(np.sqrt(10 / 4))
    assert rms_code_norm(codes[:, :32]) == pytest.approx(np.sqrt(9 / 2))
    assert rms_code_norm(np.zeros((3, 32))) == 1.0
