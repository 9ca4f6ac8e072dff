"""A second modality (modality.use = "depth" or "gray+depth"): the depth mapping, the choice of
(goal, modality), and runs from the CLI that resume after SIGKILL with identical metrics."""

from __future__ import annotations

import numpy as np
import pytest
from killed_runs import assert_a_killed_run_resumes_identically, lettuce_agent, run_arrays, view_recording
from rrd_reading import read_recording

from agent.learner.camera_images import DEPTH_FAR_M, DEPTH_NEAR_M, depth_to_uint8
from agent.learner.interest import InterestModel, choose_goal_and_modality
from agent.runs.config import RunConfig, with_overrides
from agent.runs.run import load_run_checkpoint, start_run


@pytest.fixture(scope="module")
def depth_assets(assets, tmp_path_factory):
    """The ``assets`` grid (50 mm) rendered with depth too, and a cache folder for the depth CAE."""
    from agent.runs.config import SimulatorConfig
    from agent.runs.data import render_grid, save_images
    from agent.runs.run_inputs import make_simulator

    root = tmp_path_factory.mktemp("depth-assets")
    sim = make_simulator(SimulatorConfig(kind="live"), channels=("gray", "depth"))
    try:
        save_images(root / "images.npz", render_grid(sim, 50.0, progress=False))
    finally:
        sim.close()
    (root / "cache").mkdir()
    return root


@pytest.fixture
def depth_cache(depth_assets, monkeypatch):
    """Every test (and its subprocesses) trains the depth CAE into one cache, once."""
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(depth_assets / "cache"))


def options(assets, depth_assets, use: str, **more) -> list[str]:
    settings = {
        "data.images": depth_assets / "images.npz",
        "cae.checkpoint": assets / "cae" / "cae.pt",  # the gray CAE; depth's is trained
        "cae.preset": "fast",
        "cae.epochs": 4,
        "simulator.kind": "replay",
        "simulator.dataset": depth_assets / "images.npz",
        "simulator.spacing_mm": 10.0,
        "modality.use": use,
        "loop.checkpoint_every": 20,
        "loop.metrics_every": 20,
        "iterations": 80,
    } | more
    return [option for key, value in settings.items() for option in ("--set", f"{key}={value}")]


def test_depth_maps_to_uint8_near_bright_and_far_planes_dark():
    depth = np.linspace(0.1, 0.6, 5001)
    mapped = depth_to_uint8(depth)
    assert mapped.dtype == np.uint8
    assert (np.diff(mapped.astype(int)) <= 0).all(), "nearer is never darker"
    assert mapped[depth <= DEPTH_NEAR_M].min() == 255 and mapped[depth >= DEPTH_FAR_M].max() == 0
    assert len(np.unique(mapped)) == 256  # the whole range between near and far is used
    np.testing.assert_array_equal(depth_to_uint8(np.array([np.nan, np.inf, -np.inf])), 0)
    assert depth_to_uint8(np.array(0.4)) == 64  # the bed at the default camera height


def test_rendered_depth_shows_the_bed_dark_and_the_plants_brighter(depth_assets):
    with np.load(depth_assets / "images.npz") as data:
        depth = data["depth"]
    mapped = depth_to_uint8(depth)
    assert depth.shape == mapped.shape == (256, 64, 64)
    assert np.median(mapped) == 64 and mapped.max() > 90


def test_interest_over_goal_and_modality_picks_the_max_lp_pair():
    goals, modalities = 9, 2
    interest = InterestModel(goals * modalities)
    rng = np.random.default_rng(0)
    interest.update(7 * modalities + 1, 0.5)  # goal 7 in depth learns fastest
    interest.update(3 * modalities + 0, 0.2)
    chosen = [choose_goal_and_modality(interest, rng, modalities) for _ in range(200)]
    greedy = [(goal, modality) for goal, modality, choice in chosen if not choice.random]
    assert greedy and set(greedy) == {(7, 1)}
    drawn = {(goal, modality) for goal, modality, choice in chosen if choice.random}
    assert {modality for _, modality in drawn} == {0, 1} and max(g for g, _ in drawn) < goals


def test_interest_with_one_modality_chooses_as_before():
    old, new = InterestModel(9), InterestModel(9)
    old_rng, new_rng, pe_rng = (np.random.default_rng(s) for s in (3, 3, 4))
    for _ in range(300):
        choice = old.choose_goal(old_rng)
        assert choose_goal_and_modality(new, new_rng, 1) == (choice.goal, 0, choice)
        goal = choice.goal
        pe = float(pe_rng.random())
        old.update(goal, pe)
        new.update(goal, pe)


def test_a_bad_modality_is_refused_naming_the_key_and_the_choices(assets, tmp_path):
    with pytest.raises(ValueError, match=r"modality\.use = 'rgb'; choose one of gray, depth, gray\+depth"):
        with_overrides(RunConfig(), {"modality.use": "rgb"})
    with pytest.raises(ValueError, match="goals.strategy = 'som-online' maps the codes of one modality"):
        with_overrides(RunConfig(), {"modality.use": "gray+depth", "goals.strategy": "som-online"})
    process = lettuce_agent("run", "-o", str(tmp_path / "run"), "--quiet", "--set", "modality.use=rgb")
    assert process.wait() != 0
    assert "modality.use = 'rgb'; choose one of gray, depth, gray+depth" in process.stderr.read().decode()


def test_gray_and_depth_from_the_cli_fit_both_models_and_a_killed_run_resumes_identically(
    assets, depth_assets, depth_cache, tmp_path
):
    whole = tmp_path / "whole"
    run_options = options(assets, depth_assets, "gray+depth")
    process = lettuce_agent("run", "-o", str(whole), "--quiet", *run_options)
    assert process.wait() == 0, process.stderr.read().decode()
    reference, setup = run_arrays(whole / "metrics.npz"), run_arrays(whole / "setup.npz")
    assert setup["modality_names"].tolist() == ["gray", "depth"]
    np.testing.assert_array_equal(setup["goal_code"], setup["goal_code_gray"])
    assert setup["goal_code_depth"].shape == (9, 32) and setup["goal_depth"].dtype == np.uint8
    chosen = reference["it_modality"]
    assert chosen.shape == (80,) and set(chosen.tolist()) == {0, 1}, "both modalities chosen"
    assert reference["it_lp"].shape == (80, 18)  # LP per (goal, modality): entry goal * 2 + modality
    lp = reference["it_lp"].reshape(80, 9, 2)
    assert (lp[:, :, 0] > 0).any() and (lp[:, :, 1] > 0).any()
    evaluations = len(reference["eval_iteration"])
    for name in ("forward_mse", "inverse_mse", "forward_r2", "inverse_r2", "goal_error_mm"):
        assert reference[f"eval_modality_{name}"].shape == (evaluations, 2)
    np.testing.assert_array_equal(reference["eval_modality_forward_r2"][:, 0], reference["eval_forward_r2"])
    forward_r2 = reference["eval_modality_forward_r2"]
    assert (forward_r2[-1] > forward_r2[0]).all(), "both forward models learn"
    saved = load_run_checkpoint(whole / "checkpoint.pt")["state"]
    assert len(saved["modalities"]["models"]) == 1  # depth's (forward, inverse); gray's are the state's own

    recording = tmp_path / "view.rrd"
    view_recording(whole, recording)
    entities = read_recording(recording)
    assert entities["series/selected_modality"].rows["Scalars"] == 80
    assert any(path.endswith("/depth") and "DepthImage" in e.archetypes for path, e in entities.items())

    assert_a_killed_run_resumes_identically(tmp_path / "killed", reference, *run_options)


def test_depth_alone_replays_a_cached_scan_with_depth(depth_cache, tmp_path):
    """Without a dataset the replay scans the bed with depth under its own cache key."""
    from agent.runs.run_inputs import replay_dataset
    from lettuce_mj.datasets.dataset import open_dataset

    simulator = {"simulator.kind": "replay", "simulator.scan_spacing_mm": 50.0, "simulator.spacing_mm": 10.0}
    config = with_overrides(
        RunConfig(),
        simulator | {"modality.use": "depth", "cae.preset": "fast", "cae.epochs": 4, "iterations": 40},
    )
    start_run(config, tmp_path / "run", progress=False)
    scan = replay_dataset(config.simulator, channels=("gray", "depth"))
    assert scan.name.endswith("-scan50mm-gray-depth.zarr") and scan.is_dir()
    assert set(open_dataset(scan).channels) == {"gray", "depth"}
    gray = replay_dataset(config.simulator)  # a gray run keeps the gray scan's key
    assert gray.name == scan.name.replace("-gray-depth", "") and open_dataset(gray).channels == ("gray",)
    m, setup = run_arrays(tmp_path / "run" / "metrics.npz"), run_arrays(tmp_path / "run" / "setup.npz")
    assert setup["modality_names"].tolist() == ["depth"]
    np.testing.assert_array_equal(setup["goal_code"], setup["goal_code_depth"])
    np.testing.assert_array_equal(m["it_modality"], 0)
    np.testing.assert_array_equal(m["eval_modality_forward_r2"][:, 0], m["eval_forward_r2"])
    assert m["eval_forward_r2"][-1] > m["eval_forward_r2"][0]


def test_a_live_gantry_renders_and_encodes_depth_samples(assets, depth_assets, depth_cache, tmp_path):
    config = with_overrides(
        RunConfig(),
        {
            "data.images": str(depth_assets / "images.npz"),
            "cae.checkpoint": str(assets / "cae" / "cae.pt"),
            "cae.preset": "fast",
            "cae.epochs": 4,
            "simulator.kind": "live",
            "simulator.spacing_mm": 50.0,
            "modality.use": "gray+depth",
            "iterations": 12,
        },
    )
    start_run(config, tmp_path / "run", progress=False)
    m = run_arrays(tmp_path / "run" / "metrics.npz")
    assert m["it_modality"].shape == (12,) and np.isfinite(m["eval_modality_forward_mse"]).all()
    assert m["it_fits"].sum() > 0


def test_a_report_gives_each_modalitys_scores_and_how_often_it_was_chosen(
    assets, depth_assets, depth_cache, tmp_path
):
    from agent.results.report import write_report
    from agent.runs.sweep import load_sweep, run_sweep

    sweep = tmp_path / "modalities.toml"
    sweep.write_text(
        f"""
base = "one-slot-adam"
seeds = [0, 1]
[grid]
"modality.use" = ["gray", "gray+depth"]
[set]
iterations = 40
"data.images" = "{depth_assets / "images.npz"}"
"simulator.dataset" = "{depth_assets / "images.npz"}"
"simulator.spacing_mm" = 10.0
"cae.checkpoint" = "{assets / "cae" / "cae.pt"}"
"cae.preset" = "fast"
"cae.epochs" = 4
"memory.mem_size" = 2
"loop.metrics_every" = 20
"""
    )
    run_sweep(load_sweep(sweep), tmp_path / "runs", workers=2, progress=False)
    written = write_report(tmp_path / "runs", tmp_path / "report")
    rows = {(row["config"], row["modality"]): row for row in written["modalities"]}
    assert set(rows) == {("use-gray+depth", "gray"), ("use-gray+depth", "depth")}  # gray alone: main table
    runs = [run_arrays(tmp_path / "runs" / "use-gray+depth" / f"seed-{s}" / "metrics.npz") for s in (0, 1)]
    for index, name in enumerate(("gray", "depth")):
        row = rows[("use-gray+depth", name)]
        logged = np.mean([m["eval_modality_forward_r2"][-1, index] for m in runs])
        assert row["forward_r2"]["mean"] == pytest.approx(logged)
        assert row["chosen_share"]["mean"] == pytest.approx(
            np.mean([np.mean(m["it_modality"] == index) for m in runs])
        )
    assert sum(
        rows[("use-gray+depth", n)]["chosen_share"]["mean"] for n in ("gray", "depth")
    ) == pytest.approx(1)
    assert {(t["config"], t["versus"]) for t in written["comparisons"]} == {("use-gray+depth", "use-gray")}
    assert "| use-gray+depth | depth | 2 |" in (tmp_path / "report" / "summary.md").read_text()
