"""Whole runs on the live simulator: fit batching, determinism, kill-and-resume, learning, figures."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from killed_runs import assert_a_killed_run_resumes_identically, kill_after_first_checkpoint, run_arrays
from small_runs import small_run_config

from agent.checkpoint import save_torch
from agent.learner.loop import new_state, run_iterations
from agent.learner.motor import MotorSpace
from agent.networks.cae import load_cae
from agent.results.figures import run_figures
from agent.runs.config import RunConfig, to_toml, with_overrides
from agent.runs.data import load_images
from agent.runs.run import configure_torch, make_targets, resume_run, start_run
from agent.runs.run_inputs import make_simulator
from lettuce_mj.files import LockedError, exclusive_lock
from lettuce_mj.sim.workspace import WORKSPACE_MM

MOTOR = MotorSpace(*WORKSPACE_MM)


def small_config(assets, **overrides) -> RunConfig:
    """160 iterations on the ``assets`` fixture's grid and CAE, a checkpoint every 40."""
    return small_run_config(assets, **({"loop.checkpoint_every": 40, "iterations": 160} | overrides))


def metrics(run_dir) -> dict:
    with np.load(run_dir / "metrics.npz") as data:
        return {key: data[key] for key in data.files}


@pytest.fixture(scope="module")
def reference_run(assets, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("reference") / "run"
    start_run(small_config(assets), run_dir, progress=False)
    return run_dir


def test_a_fit_every_16_samples_on_new_samples_plus_memory(assets):
    config = small_config(assets, **{"memory.mem_size": 2, "iterations": 60, "data.test_from": "all"})
    configure_torch(config)
    sim = make_simulator(config.simulator)
    cae = load_cae(assets / "cae" / "cae.pt")
    state = new_state(config)
    images = load_images(assets / "images.npz")
    targets, _ = make_targets(config, images, cae, state.rngs["setup"], MotorSpace(*sim.workspace_mm))
    fit_sizes, memory_sizes = [], []
    fit = state.pairs[0].fit

    def recording_fit(motor, code, generator):
        fit_sizes.append(len(motor))
        memory_sizes.append(state.memory.size)
        return fit(motor, code, generator)

    state.pairs[0].fit = recording_fit
    try:
        run_iterations(state, config, sim, cae, targets)
    finally:
        sim.close()
    total = sum(len(s) for s in state.log.sample_iteration)
    assert len(fit_sizes) == sum(state.log.fits) == total // 16 >= 4
    assert memory_sizes == [min(16 * k, 32) for k in range(len(fit_sizes))]
    assert fit_sizes == [16 + size for size in memory_sizes]
    assert len(state.batcher.motor) == total % 16


def test_test_images_can_be_held_out_of_the_cae_training(assets):
    from agent.networks.cae_train import split

    images, cae = load_images(assets / "images.npz"), load_cae(assets / "cae" / "cae.pt")
    config = small_config(assets, **{"data.test_from": "cae-held-out", "data.test_size": 20})
    _, saved = make_targets(config, images, cae, np.random.default_rng(0), MOTOR)
    held_out = split(len(images), 0.1, 0)[1]
    assert set(saved["test_index"]) <= set(held_out) and len(saved["test_index"]) == 20
    with pytest.raises(ValueError, match="exceeds the 26 images"):
        make_targets(
            small_config(assets, **{"data.test_from": "cae-held-out"}),
            images,
            cae,
            np.random.default_rng(0),
            MOTOR,
        )


def test_same_seed_same_metrics(assets, reference_run, tmp_path):
    start_run(small_config(assets), tmp_path / "again", progress=False)
    first, second = metrics(reference_run), metrics(tmp_path / "again")
    assert first.keys() == second.keys()
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)
    other = tmp_path / "other-seed"
    start_run(small_config(assets, seed=1, iterations=60), other, progress=False)
    assert not np.array_equal(metrics(other)["it_command"], first["it_command"][:60])


@pytest.mark.parametrize("optimizer", ["sgd", "adam"])
def test_fused_and_autograd_fit_paths_give_the_same_run(assets, tmp_path, optimizer):
    runs = {}
    for implementation in ("fused", "autograd"):
        overrides = {
            "iterations": 30,
            "simulator.kind": "replay",
            "simulator.dataset": str(assets / "images.npz"),
            "simulator.spacing_mm": 10.0,
            "models.optimizer": optimizer,
            "models.lr": 1e-3,
            "models.implementation": implementation,
        }
        start_run(small_config(assets, **overrides), tmp_path / implementation, progress=False)
        runs[implementation] = metrics(tmp_path / implementation)
    assert runs["fused"]["it_fits"].sum() > 20
    for key in ("eval_forward_mse", "eval_inverse_mse", "eval_goal_prediction", "it_command", "it_pe"):
        fused, autograd = runs["fused"][key], runs["autograd"][key]
        np.testing.assert_allclose(fused, autograd, rtol=1e-3, atol=1e-4, err_msg=key)


def test_sigkill_then_resume_gives_the_uninterrupted_metrics(assets, reference_run, tmp_path):
    config_path = tmp_path / "config.toml"
    config_path.write_text(to_toml(small_config(assets)))
    run_dir = tmp_path / "killed"
    kill_after_first_checkpoint(run_dir, "run", "--config", str(config_path), "-o", str(run_dir), "--quiet")
    resume_run(run_dir, progress=False)
    expected, resumed = metrics(reference_run), metrics(run_dir)
    for key in expected:
        np.testing.assert_array_equal(resumed[key], expected[key], err_msg=key)


def test_the_forward_model_learns_beyond_the_mean_with_memory(assets, tmp_path):
    """The configuration docs/results.md recommends (one-slot memory), on a small replay:
    the forward model beats predicting the test-set mean (R² >= 0.3), memory helps, and
    R² is what metrics.npz and summary.json report."""
    from agent.runs.config import load_config

    replay = {
        "data.images": str(assets / "images.npz"),
        "cae.checkpoint": str(assets / "cae" / "cae.pt"),
        "simulator.dataset": str(assets / "images.npz"),
        "iterations": 1200,
        "loop.checkpoint_every": 1200,
    }
    summaries = {}
    for mem_size in (0, 20):
        config = load_config("one-slot", replay | {"memory.mem_size": mem_size})
        summaries[mem_size] = start_run(config, tmp_path / f"mem-{mem_size}", progress=False)
    m = metrics(tmp_path / "mem-20")
    with np.load(tmp_path / "mem-20" / "setup.npz") as setup:
        codes = setup["test_code"]
        truth = setup["goal_position_mm"] / 750
    baseline = ((codes - codes.mean(axis=0)) ** 2).sum(axis=1).mean()
    np.testing.assert_allclose(m["eval_forward_r2"], 1 - m["eval_forward_mse"] / baseline, rtol=1e-6)
    assert summaries[20]["forward_mean_predictor_mse"] == pytest.approx(baseline)
    assert summaries[20]["forward_r2"]["last"] == m["eval_forward_r2"][-1]
    assert summaries[20]["forward_r2"]["last"] >= 0.3, summaries[20]["forward_r2"]
    assert summaries[20]["inverse_r2"]["last"] >= 0.3, summaries[20]["inverse_r2"]
    assert summaries[20]["forward_r2"]["last"] > summaries[0]["forward_r2"]["last"]
    error = np.linalg.norm(m["eval_goal_prediction"] - truth, axis=2).mean(axis=1) * 750
    np.testing.assert_allclose(m["eval_goal_error_mm"], error, rtol=1e-5)
    assert error[-1] < 0.5 * error[0], "inverse predictions of the goals move toward the truth"


def test_figures_from_a_run_directory(reference_run):
    paths = run_figures(reference_run)
    assert [p.name for p in paths] == [
        "explored.png",
        "goal_predictions.png",
        "learning_progress.png",
        "mse.png",
        "cae_reconstruction.png",
    ]
    assert all(p.stat().st_size > 5000 for p in paths)


def test_the_authors_preset_runs_one_image_per_move_and_a_sliding_window(assets, tmp_path):
    from agent.runs.config import load_config

    overrides = {
        "data.images": str(assets / "images.npz"),
        "cae.checkpoint": str(assets / "cae" / "cae.pt"),
        "simulator.dataset": str(assets / "images.npz"),
        "memory.mem_size": 1,
        "iterations": 60,
    }
    summary = start_run(load_config("authors", overrides), tmp_path / "authors", progress=False)
    m = metrics(tmp_path / "authors")
    assert summary["samples"] == 60, "endpoint mode: one image per move"
    # The window holds 16 samples after 16 moves, and memory (16 slots) is full after its first
    # offer: no fit before that (the fill phase), then a fit per move on the last 16 samples.
    np.testing.assert_array_equal(m["it_fits"], [0] * 16 + [1] * 44)
    assert m["eval_memory_fill"][-1] == 16
    assert m["it_command_random"][:16].all(), "only random commands while memory fills"
    assert not m["it_command_random"][16:].all()
    # No LP update after a random command: every LP stays as it was (no decay either).
    lp, random_command = m["it_lp"], m["it_command_random"]
    unchanged = np.all(lp[1:] == lp[:-1], axis=1)
    np.testing.assert_array_equal(unchanged[random_command[1:]], True)
    assert not unchanged[~random_command[1:]].all()


def test_the_paper_updates_lp_and_fits_while_memory_fills(assets, tmp_path):
    config = small_config(assets, iterations=40, **{"memory.mem_size": 20})
    start_run(config, tmp_path / "paper", progress=False)
    m = metrics(tmp_path / "paper")
    assert m["eval_memory_fill"][-1] < 320, "memory still filling"
    assert m["it_fits"].sum() > 0 and not m["it_command_random"].all()
    lp, random_command = m["it_lp"], m["it_command_random"]
    changed = ~np.all(lp[1:] == lp[:-1], axis=1)
    assert changed[random_command[1:]].any(), "random-command iterations update LP too"


def test_a_cold_image_cache_gives_the_same_run_as_a_warm_one(assets, tmp_path, monkeypatch):
    """Rendering the image grid on first use moves the camera; the run must not start there."""
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    config = with_overrides(
        small_config(assets, iterations=20),
        {"data.images": "", "data.grid_spacing_mm": 100.0, "loop.checkpoint_every": 20, "data.test_size": 20},
    )
    start_run(config, tmp_path / "cold", progress=False)  # renders and caches the grid
    start_run(config, tmp_path / "warm", progress=False)
    cold, warm = metrics(tmp_path / "cold"), metrics(tmp_path / "warm")
    for key in cold:
        np.testing.assert_array_equal(cold[key], warm[key], err_msg=key)


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda text: text.replace("mem_size = 20", "mem_size = 5"), "memory.mem_size (checkpoint 20"),
        (lambda text: text.split("[memory]")[0], "loop.checkpoint_every (checkpoint 10, config.toml 500)"),
    ],
)
def test_resume_refuses_a_config_that_differs_from_the_checkpoint(assets, tmp_path, edit, named):
    run_dir = tmp_path / "run"
    start_run(small_config(assets, iterations=20, **{"loop.checkpoint_every": 10}), run_dir, progress=False)
    (run_dir / "summary.json").unlink()  # as if killed after its last checkpoint
    config = run_dir / "config.toml"
    config.write_text(edit(config.read_text()))
    with pytest.raises(ValueError, match="config.toml differs from the config its checkpoint") as error:
        resume_run(run_dir, progress=False)
    assert named in str(error.value)


def test_paper_defaults_replay_a_cached_scan_every_5_mm(assets, tmp_path, monkeypatch):
    """With no dataset the default replay scans the bed once, caches it, and samples every 5 mm."""
    from agent.runs.config import SimulatorConfig
    from agent.runs.run_inputs import replay_dataset
    from lettuce_mj.beds.layout import save_layout
    from lettuce_mj.beds.layout_generators import grid_layout
    from lettuce_mj.datasets import scan as scan_module

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    layout = save_layout(grid_layout(3, columns=2, rows=1, spacing_mm=200.0), tmp_path / "bed.json")
    simulator = {"simulator.layout": str(layout), "simulator.scan_spacing_mm": 100.0}
    config = with_overrides(  # the paper's defaults, but for the bed and the given CAE and images
        RunConfig(),
        simulator
        | {
            "data.images": str(assets / "images.npz"),
            "cae.checkpoint": str(assets / "cae" / "cae.pt"),
            "iterations": 12,
        },
    )
    assert (config.simulator.kind, config.simulator.spacing_mm) == ("replay", 5.0)
    start_run(config, tmp_path / "first", progress=False)
    stored = replay_dataset(config.simulator)
    assert stored.parent == tmp_path / "cache" / "agent" / "scans"

    def no_second_scan(*args, **kwargs):
        raise AssertionError("the cached scan must be reused")

    monkeypatch.setattr(scan_module, "scan", no_second_scan)
    start_run(config, tmp_path / "second", progress=False)
    assert replay_dataset(SimulatorConfig(**{k.split(".")[1]: v for k, v in simulator.items()})) == stored
    m = metrics(tmp_path / "second")
    start = np.zeros(2)
    for iteration, command in enumerate(m["it_command"] * 750):
        length = np.hypot(*(command - start))
        count = np.count_nonzero(m["sample_iteration"] == iteration)
        assert count == np.floor(length / 5.0 - 1e-9) + 1 or count == np.floor(length / 5.0) + 1
        start = m["sample_position_mm"][m["sample_iteration"] == iteration][-1]
    sampling = json.loads((tmp_path / "second" / "summary.json").read_text())["sampling_this_session"]
    assert sampling["samples"] == len(m["sample_iteration"]) + 1  # and the start at home
    assert sampling["grid_spacing_mm"] == 100.0 and sampling["outside_recording"] == 0
    assert 0 < sampling["mean_nearest_mm"] <= sampling["worst_nearest_mm"] <= 100.0 / np.sqrt(2) + 1e-9


def test_summary_records_versions_code_cae_and_image_set(assets, reference_run):
    import hashlib
    import json

    from lettuce_mj.files import arrays_sha256

    origin = json.loads((reference_run / "summary.json").read_text())["provenance"]
    assert origin["versions"]["torch"].startswith("2.") and origin["versions"]["lettuce-mj"]
    cae = assets / "cae" / "cae.pt"
    assert origin["cae_checkpoint"] == {
        "path": str(cae.resolve()),
        "sha256": hashlib.sha256(cae.read_bytes()).hexdigest(),
        "shipped": False,
    }
    images = load_images(assets / "images.npz")
    assert origin["image_set_sha256"] == arrays_sha256(images.gray, images.positions_mm)
    assert origin["git_commit"] is None or len(origin["git_commit"].split("+")[0]) == 40


def test_a_second_writer_of_a_run_directory_is_refused(assets, tmp_path):
    run_dir = tmp_path / "run"
    start_run(small_config(assets, iterations=20, **{"loop.checkpoint_every": 10}), run_dir, progress=False)
    (run_dir / "summary.json").unlink()  # as if killed after its last checkpoint
    before = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    with exclusive_lock(run_dir, "run directory"):
        with pytest.raises(LockedError, match="run directory .* is in use by process"):
            resume_run(run_dir, progress=False)
        with pytest.raises(LockedError, match="in use by process"):
            start_run(small_config(assets), tmp_path / "run", progress=False)
    assert {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()} == before


def test_resume_removes_the_temporary_files_a_kill_left(assets, tmp_path):
    run_dir = tmp_path / "run"
    start_run(small_config(assets, iterations=20, **{"loop.checkpoint_every": 10}), run_dir, progress=False)
    (run_dir / "summary.json").unlink()
    (run_dir / ".checkpoint.pt.k3j4.tmp").write_bytes(b"half a checkpoint")
    (run_dir / ".metrics.npz.x8y9.tmp").write_bytes(b"half the metrics")
    resume_run(run_dir, progress=False)
    assert not list(run_dir.glob("*.tmp")) and (run_dir / "summary.json").exists()


@pytest.mark.parametrize("part", ["state", "memory"])
def test_resume_of_a_checkpoint_missing_part_of_its_state_is_a_clear_error(assets, tmp_path, part):
    run_dir = tmp_path / "run"
    start_run(small_config(assets, iterations=20, **{"loop.checkpoint_every": 10}), run_dir, progress=False)
    (run_dir / "summary.json").unlink()
    saved = torch.load(run_dir / "checkpoint.pt", weights_only=False)
    del (saved if part == "state" else saved["state"])[part]
    save_torch(run_dir / "checkpoint.pt", saved)
    with pytest.raises(ValueError, match=f"checkpoint.pt does not hold a whole run state .*{part}"):
        resume_run(run_dir, progress=False)


def test_diverging_models_stop_the_run_with_a_clear_error(assets, tmp_path):
    config = small_config(assets, iterations=400, **{"models.lr": 10.0, "memory.mem_size": 2})
    diverged = r"the models diverged by iteration \d+ .*lower models.lr \(now 10\)"
    with pytest.raises(ValueError, match=diverged):
        start_run(config, tmp_path / "run", progress=False)


def test_the_cached_scan_is_remade_when_half_created_and_awaited_when_busy(tmp_path, monkeypatch):
    import threading

    from agent.runs.config import SimulatorConfig
    from agent.runs.run_inputs import replay_dataset
    from lettuce_mj.beds.layout import save_layout
    from lettuce_mj.beds.layout_generators import grid_layout
    from lettuce_mj.datasets.dataset import create_dataset, open_dataset
    from lettuce_mj.datasets.grid import Grid
    from lettuce_mj.datasets.scan import ScanConfig

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    layout = save_layout(grid_layout(3, columns=1, rows=1), tmp_path / "bed.json")
    config = SimulatorConfig(layout=str(layout), scan_spacing_mm=250.0)
    path = replay_dataset(config)  # made once, to learn its cache path
    shutil.rmtree(path)
    grid = ScanConfig(grid=Grid(spacing_mm=250.0))
    create_dataset(path, grid.grid, grid.channel_sizes(), {}, 4)
    shutil.rmtree(path / "gray")  # a run killed while the store was being created
    assert replay_dataset(config) == path and open_dataset(path).complete

    shutil.rmtree(path)
    held, release = threading.Event(), threading.Event()

    def other_run() -> None:
        with exclusive_lock(path, "scan store"):
            held.set()
            release.wait(10)

    holder = threading.Thread(target=other_run)
    holder.start()
    held.wait(10)
    threading.Timer(1.0, release.set).start()
    started = time.monotonic()
    assert replay_dataset(config) == path and open_dataset(path).complete
    assert time.monotonic() - started >= 1.0  # it waited for the other writer
    holder.join()


@pytest.mark.parametrize("old_module_name", ["agent.loop", "agent.learner.loop"])
def test_a_checkpoint_naming_the_log_by_an_earlier_module_path_still_loads(
    tmp_path, monkeypatch, old_module_name
):
    """``agent.loop``: before the agent's modules were grouped by stage; ``agent.learner.loop``:
    before the log moved to agent.learner.loop_state."""
    import types
    import zipfile

    from agent.learner.loop_state import Log
    from agent.runs.run import CHECKPOINT_FORMAT, load_run_checkpoint

    log = Log(goal=[3, 1])
    old_module = types.ModuleType(old_module_name)
    old_module.Log = Log
    monkeypatch.setitem(sys.modules, old_module_name, old_module)
    monkeypatch.setattr(Log, "__module__", old_module_name)
    save_torch(tmp_path / "checkpoint.pt", {"format": CHECKPOINT_FORMAT, "log": log})
    monkeypatch.undo()
    with zipfile.ZipFile(tmp_path / "checkpoint.pt") as archive:
        pickled = archive.read(next(n for n in archive.namelist() if n.endswith("data.pkl")))
    assert f"{old_module_name}\nLog".encode() in pickled and b"loop_state" not in pickled
    loaded = load_run_checkpoint(tmp_path / "checkpoint.pt")
    assert isinstance(loaded["log"], Log) and loaded["log"].goal == [3, 1]


def test_a_simulator_whose_images_the_cae_cannot_take_is_refused_before_anything_is_written(
    assets, tmp_path, monkeypatch
):
    from lettuce_mj.datasets.grid import GridImages
    from lettuce_mj.datasets.replay import ReplaySimulator

    grid = np.array([(x, y) for y in (0.0, 750.0) for x in (0.0, 750.0)])
    small = GridImages(grid, {"gray": np.zeros((4, 32, 32), np.uint8)})
    monkeypatch.setattr(
        "agent.runs.shipped_inputs.run_simulator", lambda _config, *_, **__: ReplaySimulator(small)
    )
    with pytest.raises(ValueError, match=r"gray images are 32x32; the CAE takes 64x64: .*--gray-size 64"):
        start_run(small_config(assets), tmp_path / "run", progress=False)
    assert not (tmp_path / "run" / "setup.npz").exists()


# The fields of the run log as checkpoints of the previous releases pickled them.
LOG_FIELDS_OF_EARLIER_RELEASES = [
    "goal",
    "goal_random",
    "command",
    "command_random",
    "pe",
    "lp",
    "fits",
    "sample_iteration",
    "sample_position_mm",
    "eval_iteration",
    "eval_forward_mse",
    "eval_inverse_mse",
    "eval_forward_r2",
    "eval_inverse_r2",
    "eval_goal_error_mm",
    "eval_goal_prediction",
    "eval_memory_fill",
    "seconds",
]


def test_a_log_pickled_by_an_earlier_release_gives_its_arrays(tmp_path):
    """A checkpoint restores the log's fields as they were written: a field the log gained
    since would be missing, and resuming such a run would fail when metrics are written."""
    from agent.learner.loop_state import Log
    from agent.runs.run import CHECKPOINT_FORMAT, load_run_checkpoint

    earlier = Log(goal=[3, 1], pe=[0.5, 0.25])
    earlier.__dict__ = {name: earlier.__dict__[name] for name in LOG_FIELDS_OF_EARLIER_RELEASES}
    save_torch(tmp_path / "checkpoint.pt", {"format": CHECKPOINT_FORMAT, "log": earlier})
    arrays = load_run_checkpoint(tmp_path / "checkpoint.pt")["log"].arrays()
    assert arrays["it_goal"].tolist() == [3, 1] and arrays["it_pe"].tolist() == [0.5, 0.25]


def _replace_images(path) -> None:
    images = load_images(path)
    np.savez(path, gray=images.gray[::-1].copy(), positions_mm=images.positions_mm)


def _replace_cae(path) -> None:
    saved = torch.load(path, weights_only=False)
    for tensor in saved["model"].values():
        tensor.mul_(0.9)
    torch.save(saved, path)


@pytest.mark.parametrize(
    ("replace", "named"),
    [(_replace_images, "images.npz"), (_replace_cae, "cae.pt")],
)
def test_resume_refuses_input_files_replaced_since_the_run_started(assets, tmp_path, replace, named):
    inputs = tmp_path / "inputs"
    shutil.copytree(assets, inputs)
    run_dir = tmp_path / "run"
    config = small_config(inputs, iterations=20, **{"loop.checkpoint_every": 10})
    start_run(config, run_dir, progress=False)
    (run_dir / "summary.json").unlink()  # as if killed after its last checkpoint
    replace(inputs / ("images.npz" if named == "images.npz" else "cae/cae.pt"))
    with pytest.raises(ValueError, match=f"{named} has changed since the run started") as error:
        resume_run(run_dir, progress=False)
    assert "lettuce-agent run" in str(error.value)
    assert not (run_dir / "summary.json").exists()


def test_provenance_records_the_cpu_and_torch_s_kernels_and_threads(reference_run):
    import json

    cpu = json.loads((reference_run / "summary.json").read_text())["provenance"]["cpu"]
    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    model = next(
        line.split(":", 1)[1].strip() for line in lscpu.splitlines() if line.startswith("Model name")
    )
    assert cpu["model"] == model and cpu["logical_cores"] > 0
    assert cpu["torch_capability"] == torch.backends.cpu.get_cpu_capability()
    assert cpu["torch_threads"] == RunConfig().loop.threads
    assert cpu["mkl"] is None or cpu["mkl"].startswith("20")


def test_a_regions_run_of_100_goals_killed_after_a_checkpoint_resumes_identically(assets, tmp_path):
    config = small_run_config(
        assets,
        iterations=80,
        **{
            "loop.checkpoint_every": 40,
            "goals.count": 100,
            "interest.mode": "regions",
            "interest.lp_rule": "competence-abs",
            "interest.choice": "proportional",
            "interest.region_split": 15,
        },
    )
    summary = start_run(config, tmp_path / "whole", progress=False)
    assert summary["interest_regions"] >= 2
    reference = run_arrays(tmp_path / "whole" / "metrics.npz")
    assert len(set(reference["it_goal"].tolist())) > 20, "goals drawn across the regions"
    config_path = tmp_path / "config.toml"
    config_path.write_text(to_toml(config))
    assert_a_killed_run_resumes_identically(tmp_path / "killed", reference, "--config", str(config_path))
