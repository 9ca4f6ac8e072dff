"""The CAE trained during a run (cae.online): its buffer, its fits, the re-encoding of codes,
and whole runs from the CLI with a SIGKILL and a resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from killed_runs import assert_a_killed_run_resumes_identically, lettuce_agent, run_arrays, view_recording
from rrd_reading import read_recording

from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.learner.online_cae import ImageBuffer, OnlineCAE, random_cae
from agent.networks.cae_train import held_out_mse
from agent.networks.config import CAEConfig
from agent.results.figures import run_figures
from agent.results.report import write_report
from agent.runs.config import RunConfig, with_overrides
from agent.runs.data import load_images
from agent.runs.sweep import load_sweep, run_sweep


def test_the_buffer_keeps_the_most_recent_images_and_round_trips():
    buffer = ImageBuffer(4, (2, 2))
    images = np.arange(6 * 4, dtype=np.uint8).reshape(6, 2, 2)
    buffer.add(images[:3])
    assert buffer.size == 3
    buffer.add(images[3:])
    kept = sorted(int(image[0, 0]) for image in buffer.contents())
    assert kept == [8, 12, 16, 20]  # images 2..5: the oldest two were overwritten
    restored = ImageBuffer(4, (2, 2))
    restored.load_state_dict(buffer.state_dict())
    np.testing.assert_array_equal(restored.contents(), buffer.contents())
    assert restored.next == buffer.next


def test_online_fits_from_random_weights_lower_the_reconstruction_loss(assets):
    gray = load_images(assets / "images.npz").gray
    online = OnlineCAE(random_cae("fast", 0), CAEConfig(online=True, online_steps=4), gray[:9], gray[9:20], 0)
    online.observe(gray[20:84])
    before = held_out_mse(online.cae, gray[20:84])
    for _ in range(15):
        online.fit()
    assert online.steps == 60
    assert held_out_mse(online.cae, gray[20:84]) < 0.5 * before


def test_reencoding_gives_memory_batcher_and_goals_the_current_encoders_codes(assets):
    gray = load_images(assets / "images.npz").gray
    online = OnlineCAE(random_cae("fast", 0), CAEConfig(online=True), gray[:9], gray[9:20], 0)
    memory = EpisodicMemory(8, 0.5, image_shape=(64, 64))
    batcher = FitBatcher(4, "paper", image_shape=(64, 64))
    motor = np.random.default_rng(0).random((10, 2))
    stale = np.zeros((10, 32), np.float32)
    for new_motor, new_code, new_gray in batcher.push(motor, stale, gray[30:40]):
        memory.add(new_motor, new_code, np.random.default_rng(1), new_gray)
    assert memory.size == 8 and len(batcher.code) == 2
    np.testing.assert_array_equal(memory.gray, gray[30:38])  # images travel with their samples
    online.observe(gray[30:40])
    online.fit()
    online.reencode(memory, batcher)
    np.testing.assert_allclose(memory.code, online.cae.encode(gray[30:38]))
    np.testing.assert_allclose(batcher.code, online.cae.encode(gray[38:40]))
    np.testing.assert_allclose(online.goal_codes, online.cae.encode(gray[:9]))


def test_bad_online_cae_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="cae.checkpoint = 'x.pt' is unused with cae.start = 'random'"):
        with_overrides(RunConfig(), {"cae.start": "random", "cae.checkpoint": "x.pt"})
    with pytest.raises(ValueError, match="cae.online_buffer"):
        with_overrides(RunConfig(), {"cae.online": True, "cae.online_buffer": 0})
    with pytest.raises(ValueError, match="cae.online and cae.start = 'random' apply to the gray CAE"):
        with_overrides(RunConfig(), {"cae.online": True, "modality.use": "gray+depth"})


def run_options(assets, **online: object) -> list[str]:
    """A 60-iteration replay run on the test assets; ``online`` adds ``cae.<key>`` settings."""
    pretrained = {} if online.get("start") == "random" else {"cae.checkpoint": assets / "cae" / "cae.pt"}
    settings = (
        pretrained
        | {
            "data.images": assets / "images.npz",
            "simulator.kind": "replay",
            "simulator.dataset": assets / "images.npz",
            "simulator.spacing_mm": 10.0,
            "loop.metrics_every": 10,
            "loop.checkpoint_every": 20,
            "iterations": 60,
        }
        | {f"cae.{key}": value for key, value in online.items()}
    )
    return [option for key, value in settings.items() for option in ("--set", f"{key}={value}")]


ONLINE = {"online": "true", "online_steps": 2, "online_reencode_every": 10}


def test_an_online_cae_run_learns_its_images_and_a_killed_run_resumes_identically(assets, tmp_path):
    whole = tmp_path / "whole"
    process = lettuce_agent(
        "run", "-o", str(whole), "--quiet", *run_options(assets, **ONLINE, start="random")
    )
    assert process.wait() == 0, process.stderr.read().decode()
    reference = run_arrays(whole / "metrics.npz")
    test_loss, recent_loss = reference["eval_cae_test_loss"], reference["eval_cae_recent_loss"]
    assert len(test_loss) == len(recent_loss) == len(reference["eval_iteration"]) == 7
    assert np.isnan(recent_loss[0])  # nothing seen yet
    assert test_loss[-1] < 0.5 * test_loss[0]  # from random weights
    assert recent_loss[-1] < recent_loss[1]  # the run's own images, reconstructed better
    assert np.isfinite(reference["eval_forward_r2"]).all()
    drawn = {path.name: path for path in run_figures(whole)}
    assert drawn["online_cae.png"].stat().st_size > 10_000
    assert drawn["mse.png"].stat().st_size > 10_000
    recording = tmp_path / "view.rrd"
    view_recording(whole, recording)
    entities = read_recording(recording)
    for entity in ("series/cae_loss/test", "series/cae_loss/recent"):
        assert entities[entity].rows["Scalars"] == len(test_loss)  # one value per evaluation

    options = run_options(assets, **ONLINE, start="random")
    assert_a_killed_run_resumes_identically(tmp_path / "killed", reference, *options)


def test_an_online_cae_from_the_pretrained_start_changes_the_codes(assets, tmp_path):
    frozen, online = tmp_path / "frozen", tmp_path / "online"
    for out, options in ((frozen, run_options(assets)), (online, run_options(assets, **ONLINE))):
        process = lettuce_agent("run", "-o", str(out), "--quiet", *options)
        assert process.wait() == 0, process.stderr.read().decode()
    a, b = run_arrays(frozen / "metrics.npz"), run_arrays(online / "metrics.npz")
    assert "eval_cae_test_loss" not in a
    np.testing.assert_array_equal(a["eval_forward_r2"][0], b["eval_forward_r2"][0])  # same start
    assert not np.array_equal(a["eval_forward_r2"], b["eval_forward_r2"])


def test_a_report_compares_online_with_frozen_against_the_current_encoders_baseline(assets, tmp_path):
    sweep = tmp_path / "online.toml"
    sweep.write_text(
        f"""
base = "one-slot-adam"
seeds = [0, 1]
[grid]
"cae.online" = [false, true]
[set]
iterations = 40
"simulator.kind" = "replay"
"simulator.dataset" = "{assets / "images.npz"}"
"data.images" = "{assets / "images.npz"}"
"cae.checkpoint" = "{assets / "cae" / "cae.pt"}"
"memory.mem_size" = 2
"loop.metrics_every" = 10
"""
    )
    run_sweep(load_sweep(sweep), tmp_path / "runs", workers=2, progress=False)
    written = write_report(tmp_path / "runs", tmp_path / "report")
    rows = {(row["config"], row["model"]): row for row in written["rows"]}
    for config in ("online-False", "online-True"):
        runs = [run_arrays(tmp_path / "runs" / config / f"seed-{s}" / "metrics.npz") for s in (0, 1)]
        logged = np.mean([m["eval_forward_r2"][-1] for m in runs])  # as each run logged it
        assert rows[(config, "forward")]["final_r2"]["mean"] == pytest.approx(logged)
    online_loss = [
        run_arrays(tmp_path / "runs" / "online-True" / f"seed-{s}" / "metrics.npz") for s in (0, 1)
    ]
    assert rows[("online-True", "forward")]["cae_test_loss"]["mean"] == pytest.approx(
        np.mean([m["eval_cae_test_loss"][-1] for m in online_loss])
    )
    assert rows[("online-True", "forward")]["cae_test_loss_first"]["mean"] == pytest.approx(
        np.mean([m["eval_cae_test_loss"][0] for m in online_loss])
    )
    assert rows[("online-False", "forward")]["cae_test_loss"] is None
    assert {(t["config"], t["versus"]) for t in written["comparisons"]} == {("online-True", "online-False")}
    assert any(Path(name).name == "online_cae_online_cae.png" for name in written["figures"])
