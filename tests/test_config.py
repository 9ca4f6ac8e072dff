"""Run configuration: the paper default, validation, overrides, presets."""

from __future__ import annotations

import pytest

from agent.runs.config import (
    RunConfig,
    config_from_dict,
    load_config,
    to_toml,
    with_overrides,
)


def test_paper_config_is_the_default_but_for_its_in_sample_test_and_round_trips(tmp_path):
    assert RunConfig().data.test_from == "auto"
    assert load_config("paper") == with_overrides(RunConfig(), {"data.test_from": "all"})
    authors = load_config("authors")
    assert (authors.interest.gain, authors.interest.decay, authors.interest.floor) == (2.0, 0.9, 0.01)
    path = tmp_path / "resolved.toml"
    path.write_text(to_toml(authors))
    assert load_config(path) == authors


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"memory": {"mem_szie": 3}}, "unknown config key 'memory.mem_szie'"),
        ({"memory": {"mem_size": -1}}, r"memory.mem_size = -1 is out of range"),
        ({"memory": {"p_em": 1.5}}, r"memory.p_em = 1.5 is out of range; it must be in \[0, 1\]"),
        ({"interest": {"gain": "two"}}, "interest.gain = 'two' is a string; it must be a number"),
        ({"iterations": 0}, "run.iterations = 0 is out of range"),
        ({"loop": {"pe": "nearest"}}, "loop.pe = 'nearest'; choose one of observation, goal"),
        ({"colour": 1}, "unknown config key 'colour'"),
        (
            {"iterations": 100, "growth": {"at": [50, 5000]}},
            r"growth\.at = \[50, 5000\]: the change at iteration 5000 never happens: the run ends after "
            r"iterations = 100.*give changes below 100 or raise iterations",
        ),
        ({"iterations": 100, "growth": {"at": [100]}}, r"the change at iteration 100 never happens"),
        (  # under a fits budget the iteration count is the cap: beyond it, still never
            {"iterations": 100, "loop": {"budget": "fits", "budget_amount": 50}, "growth": {"at": [5000]}},
            r"the change at iteration 5000 never happens: the run ends after iterations = 100 at the latest",
        ),
        (
            {"goals": {"count": 10**9}},
            r"goals\.count = 1000000000 is out of range; it must be in \[1, 1024\]",
        ),
        (
            {"goals": {"unreachable": 10**7}},
            r"goals\.unreachable = 10000000: 9 goals and 10000000 unreachable ones are more than 1024 goals",
        ),
        (
            {"world": {"distractor": "noisy-tv", "dose": 1e-300}},
            r"world\.dose = 1e-300 .* side of 7\.5e-148 mm",
        ),
    ],
)
def test_bad_config_values_name_the_field(values, message):
    with pytest.raises(ValueError, match=message):
        config_from_dict(values)


@pytest.mark.parametrize(
    "values",
    [
        {"iterations": 100, "growth": {"at": [99]}},
        {
            "iterations": 100000,
            "loop": {"budget": "fits", "budget_amount": 5000},
            "growth": {"at": [300, 600]},
        },
        {"goals": {"count": 1000, "unreachable": 24}},
        {"world": {"distractor": "flicker", "dose": 0.0002}},
    ],
)
def test_the_largest_and_smallest_sensible_values_are_accepted(values):
    config_from_dict(values)


def test_overrides_are_validated():
    assert with_overrides(RunConfig(), {"memory.p_em": 0.01}).memory.p_em == 0.01
    with pytest.raises(ValueError, match="unknown config key 'memry.p_em'"):
        with_overrides(RunConfig(), {"memry.p_em": 0.01})
    with pytest.raises(
        ValueError, match=r"unknown config key 'memory.mem_szie' \(did you mean 'memory.mem_size'\?\)"
    ):
        with_overrides(RunConfig(), {"memory.mem_szie": 3})
    with pytest.raises(ValueError, match="memory.mem_size = 'x' is a string; it must be an integer"):
        with_overrides(RunConfig(), {"memory.mem_size": "x"})
    with pytest.raises(ValueError, match="memory.p_em = -0.1"):
        with_overrides(RunConfig(), {"memory.p_em": -0.1})


def test_the_recommended_preset_is_the_adam_sweeps_configuration():
    from pathlib import Path

    from agent.runs.sweep import load_sweep, plan

    sweep = load_sweep(Path(__file__).resolve().parents[1] / "agent" / "sweeps" / "one-slot-adam.toml")
    lp_with_memory = next(
        run.config
        for run in plan(sweep, Path("."))
        if run.config_name == "mode-lp_mem_size-20" and run.seed == 0
    )
    assert load_config("one-slot-adam", {"memory.mem_size": 20, "iterations": 5000}) == lp_with_memory


def test_a_checkpoint_written_before_a_config_field_existed_matches_its_default(tmp_path):
    from agent.runs.config import to_dict
    from agent.runs.run import _check_same_config

    config = RunConfig()
    older = to_dict(config)
    del older["goals"]["som_rate"]  # as written before the field was added
    _check_same_config(older, config, tmp_path)
    changed = with_overrides(config, {"goals.som_rate": 0.5})
    with pytest.raises(ValueError, match=r"goals.som_rate \(checkpoint 0.02, config.toml 0.5\)"):
        _check_same_config(older, changed, tmp_path)


@pytest.mark.parametrize(
    "key", ["interest.noise_sigma", "simulator.spacing_mm", "models.lr", "cae.online_lr"]
)
@pytest.mark.parametrize("value", [float("inf"), float("nan")])
def test_non_finite_values_are_refused_naming_the_key(key, value):
    with pytest.raises(ValueError, match=rf"{key} = {value!r} is not a finite number"):
        with_overrides(RunConfig(), {key: value})
