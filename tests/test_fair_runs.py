"""Runs compared on the data they received: budgets of samples or fits, and a test set
rendered off the image set's grid, inside the reachable workspace."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from small_runs import small_run_config

from agent.cli.main import main
from agent.learner.motor import MotorSpace
from agent.networks.cae import load_cae
from agent.runs.config import RunConfig, with_overrides
from agent.runs.data import ImageSet, load_images
from agent.runs.run import make_targets, start_run
from agent.runs.test_images import grid_spacing, off_grid_positions


def small_config(assets, **overrides) -> RunConfig:
    values = {"data.test_size": 20, "memory.mem_size": 2, "iterations": 1000}
    return small_run_config(assets, **(values | overrides))


def arrays(path) -> dict:
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize(("budget", "amount", "every"), [("fits", 40, 10), ("samples", 300, 100)])
def test_a_run_stops_once_its_budget_is_spent_and_evaluates_at_its_multiples(
    assets, tmp_path, budget, amount, every
):
    config = small_config(
        assets, **{"loop.budget": budget, "loop.budget_amount": amount, "loop.metrics_every": every}
    )
    summary = start_run(config, tmp_path / "run", progress=False)
    metrics = arrays(tmp_path / "run" / "metrics.npz")
    spent = (
        np.cumsum(metrics["it_fits"])
        if budget == "fits"
        else np.cumsum(np.bincount(metrics["sample_iteration"], minlength=summary["iterations"]))
    )
    assert spent[-1] >= amount > spent[-2]  # the iteration that spent the budget was the last
    assert summary["budget"] == {"kind": budget, "amount": amount, "spent": int(spent[-1])}
    assert summary[budget] == spent[-1]
    counted = metrics[f"eval_{budget}"]
    assert counted[0] == 0 and counted[-1] == spent[-1]
    before = np.concatenate([[0], spent[:-1]])
    due = spent // every > before // every
    due[-1] = True  # and one when the budget is spent
    assert np.array_equal(counted[1:], spent[due])  # one evaluation per crossed multiple
    per_image = metrics["eval_forward_sq_error"]
    assert per_image.shape == (len(counted), 20)
    assert np.allclose(per_image.mean(axis=1), metrics["eval_forward_mse"])


def test_arms_given_the_same_fits_budget_end_on_the_same_fits(assets, tmp_path):
    fits = {}
    for mode in ("lp", "babbling"):
        config = small_config(
            assets, **{"loop.budget": "fits", "loop.budget_amount": 30, "interest.mode": mode}
        )
        summary = start_run(config, tmp_path / mode, progress=False)
        fits[mode] = (summary["fits"], summary["iterations"])
    assert 30 <= fits["lp"][0] <= 32 and 30 <= fits["babbling"][0] <= 32  # a move adds at most 2 fits here


def test_off_grid_positions_are_distinct_cell_centres_inside_the_workspace():
    positions = off_grid_positions((0.0, 750.0), 50.0, 60, np.random.default_rng(3))
    assert len(np.unique(positions, axis=0)) == 60
    assert np.all((positions > 0) & (positions < 750))
    assert np.allclose((positions - 25.0) / 50.0, np.round((positions - 25.0) / 50.0))
    with pytest.raises(ValueError, match="data.test_size = 300 exceeds the 225 cell centres"):
        off_grid_positions((0.0, 750.0), 50.0, 300, np.random.default_rng(0))


def test_grid_spacing_is_found_and_a_scatter_of_positions_refused():
    axis = np.arange(0.0, 100.1, 25.0)
    grid = np.array([(x, y) for y in axis for x in axis])
    assert grid_spacing(grid) == 25.0
    rectangle = np.array([(x, y) for y in (10.0, 35.0) for x in axis])  # y from its own origin
    assert grid_spacing(rectangle) == 25.0
    with pytest.raises(ValueError, match="form no grid of one spacing: set data.test_from = 'all'"):
        grid_spacing(np.random.default_rng(0).uniform(0, 750, (64, 2)))


def test_the_default_test_set_is_rendered_off_the_grid_and_cached(assets, tmp_path, monkeypatch):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    images = load_images(assets / "images.npz")
    config = small_config(assets, **{"iterations": 2})
    start_run(config, tmp_path / "a", progress=False)
    setup = arrays(tmp_path / "a" / "setup.npz")
    test = setup["test_position_mm"]
    grid = {tuple(p) for p in images.positions_mm}
    assert not grid & {tuple(p) for p in test}  # no test image is an image of the set
    assert np.all(setup["test_index"] == -1) and setup["test_learnable"].all()
    assert str(setup["test_from"]) == "off-grid"
    assert np.all(MotorSpace(0.0, 750.0).reaches(setup["goal_position_mm"]))
    cached = list((tmp_path / "cache").rglob("test-sets/*.npz"))
    assert len(cached) == 1
    stamp = cached[0].stat().st_mtime_ns
    start_run(config, tmp_path / "b", progress=False)  # same seed: the same positions, from the cache
    assert cached[0].stat().st_mtime_ns == stamp
    assert np.array_equal(arrays(tmp_path / "b" / "setup.npz")["test_code"], setup["test_code"])
    other = with_overrides(config, {"seed": 1})
    start_run(other, tmp_path / "c", progress=False)
    assert not np.array_equal(arrays(tmp_path / "c" / "setup.npz")["test_position_mm"], test)
    fixed = [with_overrides(config, {"seed": seed, "data.test_seed": 7}) for seed in (0, 1)]
    for seed, run_config in enumerate(fixed):
        start_run(run_config, tmp_path / f"fixed-{seed}", progress=False)
    assert np.array_equal(
        arrays(tmp_path / "fixed-0" / "setup.npz")["test_position_mm"],
        arrays(tmp_path / "fixed-1" / "setup.npz")["test_position_mm"],
    )


def test_goals_and_in_sample_test_images_come_only_from_the_reachable_workspace(assets):
    images = load_images(assets / "images.npz")
    beyond = ImageSet(
        images.positions_mm + 100.0, images.gray
    )  # 100..850 mm: the last two rows and columns beyond
    cae = load_cae(assets / "cae" / "cae.pt")
    config = small_config(assets, **{"data.test_from": "all"})
    _, saved = make_targets(config, beyond, cae, np.random.default_rng(0), MotorSpace(0.0, 750.0))
    reaches = MotorSpace(0.0, 750.0).reaches
    assert reaches(saved["goal_position_mm"]).all() and reaches(saved["test_position_mm"]).all()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "loop.budget=fits"], r"loop.budget_amount = 0 is out of range; it must be >= 1"),
        (["--set", "loop.budget=samples", "--set", "loop.budget_amount=0"], r"loop.budget_amount = 0"),
        (["--set", "loop.budget=hours"], r"loop.budget = 'hours'; choose one of iterations, samples, fits"),
        (["--set", "data.test_seed=-2"], r"data.test_seed = -2 is out of range"),
    ],
)
def test_bad_budgets_are_refused_naming_the_field(monkeypatch, capsys, tmp_path, args, message):
    out = tmp_path / "run"
    monkeypatch.setattr(sys, "argv", ["lettuce-agent", "run", "-o", str(out), "-q", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    error = capsys.readouterr().err
    assert exit_info.value.code == 2 and re.search(message, error), error
    assert not out.exists()


def test_a_recorded_store_cannot_give_an_off_grid_test_set(tmp_path):
    from agent.runs.run_inputs import off_grid_test_images

    replay = with_overrides(RunConfig(), {"simulator.dataset": str(tmp_path / "photos.zarr")})
    assert replay.data.test_source(replay.simulator) == "all"  # auto: what a recorded store allows
    config = with_overrides(replay, {"data.test_from": "off-grid"})
    with pytest.raises(ValueError, match="set data.test_from = 'all' or 'cae-held-out'"):
        off_grid_test_images(config, np.zeros((1, 2)))


def test_unreachable_goals_are_images_of_another_bed_at_reachable_positions(assets, tmp_path, monkeypatch):
    from agent.runs.run_inputs import off_grid_test_images

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    config = small_config(assets, **{"iterations": 2, "goals.unreachable": 3})
    start_run(config, tmp_path / "run", progress=False)
    setup = arrays(tmp_path / "run" / "setup.npz")
    assert setup["goal_class"].tolist() == [0] * 9 + [2] * 3
    assert np.all(setup["goal_index"][9:] == -1)
    positions = setup["goal_position_mm"][9:]
    assert np.all(MotorSpace(0.0, 750.0).reaches(positions))
    ours = off_grid_test_images(config, positions).gray  # the run's own bed at the same positions
    difference = np.abs(ours.astype(int) - setup["goal_gray"][9:].astype(int)).mean(axis=(1, 2))
    assert np.all(difference > 5), difference
    assert arrays(tmp_path / "run" / "metrics.npz")["it_lp"].shape[1] == 12
    without = small_config(assets, **{"iterations": 2})
    start_run(without, tmp_path / "without", progress=False)
    base = arrays(tmp_path / "without" / "setup.npz")
    assert np.array_equal(base["goal_position_mm"], setup["goal_position_mm"][:9])
    assert np.array_equal(base["test_position_mm"], setup["test_position_mm"])


def test_noise_goals_are_seeded_random_pixels_beside_the_same_bed_goals_and_test_set(assets, tmp_path):
    config = small_config(
        assets, **{"iterations": 2, "goals.unreachable": 3, "goals.unreachable_kind": "noise"}
    )
    start_run(config, tmp_path / "run", progress=False)
    setup = arrays(tmp_path / "run" / "setup.npz")
    assert setup["goal_class"].tolist() == [0] * 9 + [2] * 3
    noise = setup["goal_gray"][9:].astype(float)
    assert noise.min() == 0 and noise.max() == 255 and abs(noise.mean() - 127.5) < 3, "uniform pixels"
    assert abs(np.corrcoef(noise[0, :, :-1].ravel(), noise[0, :, 1:].ravel())[0, 1]) < 0.1, "no structure"
    again = small_config(
        assets, **{"iterations": 2, "goals.unreachable": 3, "goals.unreachable_kind": "noise"}
    )
    start_run(again, tmp_path / "again", progress=False)
    assert np.array_equal(arrays(tmp_path / "again" / "setup.npz")["goal_gray"], setup["goal_gray"])
    without = small_config(assets, **{"iterations": 2})
    start_run(without, tmp_path / "without", progress=False)
    base = arrays(tmp_path / "without" / "setup.npz")
    assert np.array_equal(base["goal_position_mm"], setup["goal_position_mm"][:9])
    assert np.array_equal(base["test_position_mm"], setup["test_position_mm"])
    with pytest.raises(
        ValueError, match=r"goals\.unreachable_kind = 'static'; choose one of other-bed, noise"
    ):
        with_overrides(config, {"goals.unreachable_kind": "static"})


def test_a_real_gantry_tests_on_its_own_images_and_refuses_simulated_goals_and_growth():
    grbl = with_overrides(
        RunConfig(),
        {
            "simulator.kind": "grbl",
            "simulator.port": "socket://127.0.0.1:1",
            "simulator.camera": "0",
            "data.images": "bed.npz",
        },
    )
    assert grbl.data.test_source(grbl.simulator) == "all"
    with pytest.raises(ValueError, match="a real gantry cannot show: set goals.unreachable = 0"):
        with_overrides(grbl, {"goals.unreachable": 2})
    with pytest.raises(ValueError, match="leave growth.at empty"):
        with_overrides(grbl, {"growth.at": [10]})


def test_the_shipped_curiosity_sweeps_match_every_arm_on_fits_and_preregister_their_analysis():
    from agent.runs.sweep import DEFAULT_SWEEP, load_sweep, plan

    sweeps = DEFAULT_SWEEP.parent
    for name, runs in (
        ("curiosity-default-bed", 25),
        ("curiosity-worlds", 150),
        ("curiosity-control", 60),
        ("curiosity-retest", 20),
        ("curiosity-worlds2", 60),
    ):
        spec = load_sweep(sweeps / f"{name}.toml")
        planned = plan(spec, sweeps)
        assert len(planned) == runs and spec.analysis is not None
        assert {(r.config.loop.budget, r.config.loop.budget_amount) for r in planned} == {("fits", 5000)}
        assert {r.config.data.test_source(r.config.simulator) for r in planned} == {"off-grid"}


def test_a_retest_keeps_the_seed_s_goals_and_test_set_and_redraws_the_learning(assets, tmp_path):
    runs = {}
    for retest in (0, 0, 1):
        folder = tmp_path / f"retest-{retest}-{len(runs)}"
        start_run(small_config(assets, **{"iterations": 30, "loop.retest": retest}), folder, progress=False)
        runs[folder.name] = (arrays(folder / "setup.npz"), arrays(folder / "metrics.npz"))
    (setup_a, metrics_a), (setup_b, metrics_b), (setup_r, metrics_r) = runs.values()
    assert np.array_equal(metrics_a["it_goal"], metrics_b["it_goal"]), "a run is its seed's"
    for key in ("goal_position_mm", "test_position_mm", "goal_index"):
        assert np.array_equal(setup_a[key], setup_r[key]), key
    assert not np.array_equal(metrics_a["it_goal"], metrics_r["it_goal"])
    assert not np.array_equal(metrics_a["eval_forward_mse"], metrics_r["eval_forward_mse"])
    with pytest.raises(ValueError, match=r"loop\.retest = -1 is out of range"):
        small_config(assets, **{"loop.retest": -1})
