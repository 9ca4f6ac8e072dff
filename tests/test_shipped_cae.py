"""The CAE shipped in the package: weights only, found by the image set's digest and the
training settings, checked against its recorded digest, and used by a run in place of training."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest
import torch

from agent.networks import shipped_cae
from agent.networks.cae import load_cae
from agent.networks.cae_train import CAETrainConfig, train_cae
from agent.networks.shipped_cae import SHIPPED_CAE_DIR, find_shipped_cae, ship_cae, shipped_caes
from agent.runs.config import RunConfig, with_overrides
from agent.runs.data import ImageSet, save_images
from lettuce_mj.files import arrays_sha256, file_sha256

TRAIN = CAETrainConfig(epochs=1, batch_size=8)


@pytest.fixture
def images() -> ImageSet:
    rng = np.random.default_rng(4)
    gray = (rng.random((24, 64, 64)) * np.linspace(0, 255, 64)).astype(np.uint8)
    return ImageSet(rng.uniform(0, 750, (24, 2)), gray)


@pytest.fixture
def shipped_folder(tmp_path, images, monkeypatch):
    """A package folder holding one CAE shipped for ``images`` (trained with TRAIN)."""
    train_cae(images.gray, TRAIN, tmp_path / "trained", progress=False)
    folder = tmp_path / "shipped"
    folder.mkdir()
    digest = arrays_sha256(images.gray, images.positions_mm)
    ship_cae(tmp_path / "trained" / "cae.pt", digest, "tiny", "python scripts/ship_cae.py", folder)
    monkeypatch.setattr(shipped_cae, "SHIPPED_CAE_DIR", folder)
    return folder


def test_a_shipped_cae_holds_the_trained_weights_without_the_optimiser(tmp_path, images, shipped_folder):
    trained, shipped = load_cae(tmp_path / "trained" / "cae.pt"), load_cae(shipped_folder / "tiny.pt")
    for key, tensor in trained.state_dict().items():
        torch.testing.assert_close(shipped.state_dict()[key], tensor, rtol=0, atol=0)
    assert "optimizer" not in torch.load(shipped_folder / "tiny.pt", weights_only=True)
    assert (shipped_folder / "tiny.pt").stat().st_size < (tmp_path / "trained" / "cae.pt").stat().st_size / 2
    meta = json.loads((shipped_folder / "tiny.json").read_text())
    assert meta["weights_sha256"] == file_sha256(shipped_folder / "tiny.pt")
    assert meta["train_config"] == asdict(TRAIN)
    summary = json.loads((tmp_path / "trained" / "cae_summary.json").read_text())
    assert meta["held_out_mse"] == summary["history"][-1]["held_out_mse"]


def test_it_is_found_only_for_the_same_images_and_settings(images, shipped_folder):
    digest = arrays_sha256(images.gray, images.positions_mm)
    assert find_shipped_cae(digest, TRAIN) == shipped_folder / "tiny.pt"
    assert find_shipped_cae(digest.replace(digest[0], "x"), TRAIN) is None
    assert find_shipped_cae(digest, CAETrainConfig(epochs=2, batch_size=8)) is None
    assert find_shipped_cae(digest, CAETrainConfig(epochs=1, batch_size=8, seed=1)) is None


def test_a_damaged_shipped_cae_is_an_error_naming_it_and_the_fix(images, shipped_folder):
    weights = shipped_folder / "tiny.pt"
    weights.write_bytes(weights.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(ValueError, match=r"tiny\.pt is missing or damaged.*cae\.shipped = false"):
        find_shipped_cae(arrays_sha256(images.gray, images.positions_mm), TRAIN)


def test_an_unfinished_checkpoint_is_not_shipped(tmp_path, images):
    train_cae(images.gray, TRAIN, tmp_path, progress=False)
    state = torch.load(tmp_path / "cae.pt", weights_only=False)
    state["train_config"]["epochs"] = 3
    torch.save(state, tmp_path / "cae.pt")
    with pytest.raises(ValueError, match="stopped at epoch 1 of 3"):
        ship_cae(tmp_path / "cae.pt", "digest", "tiny", "cmd", tmp_path)


def test_a_run_uses_the_shipped_cae_and_trains_none(tmp_path, images, shipped_folder, monkeypatch):
    from agent.runs.provenance import provenance
    from agent.runs.run_inputs import trained_cae

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    save_images(tmp_path / "bed.npz", images)
    settings = {"data.images": str(tmp_path / "bed.npz"), "cae.epochs": 1, "cae.batch_size": 8}
    config = with_overrides(RunConfig(), settings | {"cae.preset": "fast"})
    cae = trained_cae(config, images, progress=False)
    assert cae.checkpoint_path == (shipped_folder / "tiny.pt").resolve()
    assert not (tmp_path / "cache" / "agent" / "cae").exists(), "a CAE was trained anyway"
    assert provenance(cae.checkpoint_path, images.gray, images.positions_mm)["cae_checkpoint"]["shipped"]

    own = trained_cae(with_overrides(config, {"cae.shipped": False}), images, progress=False)
    assert own.checkpoint_path.is_relative_to(tmp_path / "cache")
    assert not provenance(own.checkpoint_path, images.gray, images.positions_mm)["cae_checkpoint"]["shipped"]


def test_the_package_ships_the_default_beds_paper_density_cae():
    """The shipped file is intact and was trained with the paper's CAE settings on the CPU preset."""
    (shipped,) = shipped_caes(SHIPPED_CAE_DIR)
    assert shipped.checked_path().stat().st_size < 4_000_000
    assert shipped.train_config == asdict(CAETrainConfig(preset="fast", epochs=50, batch_size=16))
    assert load_cae(shipped.path, "fast").trained_on["images"] == 24964


def test_training_again_with_the_same_settings_gives_the_same_weights(tmp_path, images, shipped_folder):
    """What makes a run with the shipped CAE match one with a CAE trained here by its command."""
    train_cae(images.gray, TRAIN, tmp_path / "again", progress=False)
    again, shipped = load_cae(tmp_path / "again" / "cae.pt"), load_cae(shipped_folder / "tiny.pt")
    for key, tensor in again.state_dict().items():
        torch.testing.assert_close(shipped.state_dict()[key], tensor, rtol=0, atol=0)


def test_cae_checkpoint_may_name_a_shipped_cae(tmp_path, images, shipped_folder):
    from agent.runs.run_inputs import trained_cae

    config = with_overrides(RunConfig(), {"cae.checkpoint": "tiny"})
    cae = trained_cae(config, images, progress=False)
    assert cae.checkpoint_path == (shipped_folder / "tiny.pt").resolve()
    with pytest.raises(FileNotFoundError, match="no-such-cae"):
        trained_cae(with_overrides(config, {"cae.checkpoint": "no-such-cae"}), images, progress=False)


def test_the_demo_decodes_with_the_shipped_cae_not_a_few_epochs_of_its_own():
    """Its decoded panels show plants: the 50-epoch CAE of the default bed, not 4 epochs on a grid."""
    from agent.networks.shipped_cae import checkpoint_path, is_shipped
    from agent.runs.config import load_config

    demo = checkpoint_path(load_config("demo").cae.checkpoint)
    assert is_shipped(demo)
    assert load_cae(demo).trained_on["train_config"]["epochs"] == 50


def test_a_cae_already_cached_here_comes_before_the_shipped_one(
    tmp_path, images, shipped_folder, monkeypatch
):
    """A run begun with its own cached CAE (before the shipped one existed) resumes with it."""
    from agent.runs.run_inputs import trained_cae

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    config = with_overrides(RunConfig(), {"cae.epochs": 1, "cae.batch_size": 8, "cae.preset": "fast"})
    own = trained_cae(with_overrides(config, {"cae.shipped": False}), images, progress=False)
    again = trained_cae(config, images, progress=False)
    assert again.checkpoint_path == own.checkpoint_path != (shipped_folder / "tiny.pt").resolve()


def test_a_run_that_cannot_use_the_shipped_cae_says_why_before_training(
    tmp_path, images, shipped_folder, monkeypatch, capsys
):
    from agent.runs.run_inputs import trained_cae

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    other = ImageSet(images.positions_mm + 1.0, images.gray)  # another image set, same settings
    config = with_overrides(RunConfig(), {"cae.epochs": 1, "cae.batch_size": 8, "cae.preset": "fast"})
    trained_cae(config, other, progress=False)
    assert "the CAE shipped with these settings (tiny.pt) was trained on another image set" in (
        capsys.readouterr().err
    )
