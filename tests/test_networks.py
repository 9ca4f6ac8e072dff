"""The networks: the CAE presets, the forward/inverse models, the fused fit path, CAE training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agent.networks import batched
from agent.networks.batched import BatchedPair
from agent.networks.cae import CAE, LATENT_SIZE, load_cae
from agent.networks.fit_paths import model_pair
from agent.networks.fused import FusedMLP
from agent.networks.models import OnlineModel, forward_model, inverse_model
from agent.runs.config import (
    ModelsConfig,
    RunConfig,
    with_overrides,
)


def parameters(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_paper_cae_shapes_and_parameter_count():
    cae = CAE("paper")
    # conv 1->256, 256->128, 128->128, dense 8192->32; dense 32->64, conv 1->32, 32->128, 128->512, 512->1
    encoder = (9 * 256 + 256) + (9 * 256 * 128 + 128) + (9 * 128 * 128 + 128) + (8192 * 32 + 32)
    decoder = (32 * 64 + 64) + (9 * 32 + 32) + (9 * 32 * 128 + 128) + (9 * 128 * 512 + 512) + (9 * 512 + 1)
    assert parameters(cae.encoder) == encoder == 707_360
    assert parameters(cae.decoder) == decoder == 634_369
    images = torch.rand(2, 1, 64, 64)
    assert cae.encoder(images).shape == (2, LATENT_SIZE)
    out = cae(images)
    assert out.shape == (2, 1, 64, 64) and out.min() >= 0 and out.max() <= 1


def test_fast_cae_shapes_and_parameter_count():
    cae = CAE("fast")
    assert parameters(cae) == 332_705
    gray = np.random.default_rng(0).integers(0, 256, (3, 64, 64), dtype=np.uint8)
    assert cae.encode(gray).shape == (3, LATENT_SIZE)
    assert cae.reconstruct(gray).shape == (3, 64, 64)


def test_forward_and_inverse_models_match_the_paper():
    forward, inverse = forward_model(), inverse_model()
    assert [m.out_features for m in forward if isinstance(m, torch.nn.Linear)] == [32, 320, 320, 32]
    assert [m.out_features for m in inverse if isinstance(m, torch.nn.Linear)] == [32, 320, 320, 2]
    assert sum(isinstance(m, torch.nn.Tanh) for m in forward) == 3
    assert isinstance(forward[-1], torch.nn.Linear) and isinstance(inverse[-1], torch.nn.Linear)
    assert parameters(forward) == (2 * 32 + 32) + (32 * 320 + 320) + (320 * 320 + 320) + (320 * 32 + 32)
    assert parameters(inverse) == (32 * 32 + 32) + (32 * 320 + 320) + (320 * 320 + 320) + (320 * 2 + 2)
    assert forward(torch.rand(5, 2)).shape == (5, 32)
    assert inverse(torch.rand(5, 32)).shape == (5, 2)


@pytest.mark.parametrize(
    ("optimizer", "lr", "nesterov"), [("sgd", 0.0014, False), ("sgd", 0.01, True), ("adam", 1e-3, False)]
)
@pytest.mark.parametrize("make", [forward_model, inverse_model])
def test_fused_fits_equal_the_autograd_reference(make, optimizer, lr, nesterov):
    torch.manual_seed(0)
    reference_net, fused_net = make(), make()
    fused_net.load_state_dict(reference_net.state_dict())
    options = ModelsConfig(optimizer=optimizer, lr=lr, nesterov=nesterov)
    reference, fused = OnlineModel(reference_net, options), FusedMLP(fused_net, options)
    size_in, size_out = reference_net[0].in_features, reference_net[-1].out_features
    generators = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    data = torch.Generator().manual_seed(2)
    for rows in (16, 336, 37, 176):  # full and partial minibatches
        inputs = torch.rand(rows, size_in, generator=data)
        targets = torch.randn(rows, size_out, generator=data)
        reference.fit(inputs, targets, generators[0])
        fused.fit(inputs, targets, generators[1])
    for a, b in zip(reference_net.parameters(), fused_net.parameters(), strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
    assert generators[0].get_state().equal(generators[1].get_state()), "the same shuffles"
    probe = torch.rand(8, size_in)
    torch.testing.assert_close(fused.predict(probe), reference.predict(probe), rtol=1e-4, atol=1e-5)


FITS = [("sgd", 0.0014, False), ("sgd", 0.01, True), ("adam", 1e-3, False)]


def _separate_and_batched(config: ModelsConfig, kernels: str) -> tuple:
    torch.manual_seed(0)
    fused = FusedMLP(forward_model(), config), FusedMLP(inverse_model(), config)
    torch.manual_seed(0)
    return fused, BatchedPair(forward_model(), inverse_model(), config, kernels=kernels)


@pytest.mark.parametrize("kernels", ["fused", "element-wise"])
@pytest.mark.parametrize(("optimizer", "lr", "nesterov"), FITS)
def test_batched_pair_takes_the_reference_steps_to_float_rounding(optimizer, lr, nesterov, kernels):
    """346 minibatch steps of each model (full and partial minibatches): the batched path's
    weights and optimiser state stay within 1e-4 relative (1e-5 absolute) of the fused path's."""
    config = ModelsConfig(optimizer=optimizer, lr=lr, nesterov=nesterov)
    (forward, inverse), pair = _separate_and_batched(config, kernels)
    generators = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    data = torch.Generator().manual_seed(2)
    for rows in (336, 37, 176, 336, 16, 336, 336, 176, 336, 336, 336):  # 346 steps in all
        motor, code = torch.rand(rows, 2, generator=data), torch.randn(rows, LATENT_SIZE, generator=data)
        inverse.fit(code, motor, generators[0])
        forward.fit(motor, code, generators[0])
        pair.fit(motor, code, generators[1])
    assert pair.step == forward.state["step"] == 346
    assert generators[0].get_state().equal(generators[1].get_state()), "the same shuffles"
    for reference, member in ((forward, pair.forward), (inverse, pair.inverse)):
        for a, b in zip(reference.network.parameters(), member.network.parameters(), strict=True):
            torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
        ours, theirs = member.state_dict()["optimizer"], reference.state_dict()["optimizer"]
        assert ours.keys() == theirs.keys()
        for key in set(ours) - {"step"}:
            torch.testing.assert_close(ours[key], theirs[key], rtol=1e-4, atol=1e-6)
    padding = [pair.weights[0][batched.FORWARD, :, 2:], pair.weights[-1][batched.INVERSE, 2:]]
    assert all(p.abs().max() == 0 for p in padding), "the zero padding stays zero"


@pytest.mark.parametrize("optimizer", ["sgd", "adam"])
def test_batched_state_is_the_fused_paths_format_and_round_trips(optimizer):
    """A checkpoint of either path loads into the other (runs written before resume), and a
    loaded pair continues bit for bit like the one it was saved from."""
    config = ModelsConfig(optimizer=optimizer, lr=1e-3)
    (forward, inverse), pair = _separate_and_batched(config, "fused")
    motor, code = torch.rand(48, 2), torch.randn(48, LATENT_SIZE)
    inverse.fit(code, motor, torch.Generator().manual_seed(0))
    forward.fit(motor, code, torch.Generator().manual_seed(0))
    loaded = model_pair(ModelsConfig(optimizer=optimizer, lr=1e-3))
    loaded.forward.load_state_dict(forward.state_dict())
    loaded.inverse.load_state_dict(inverse.state_dict())
    for saved, member in ((forward, loaded.forward), (inverse, loaded.inverse)):
        state = member.state_dict()
        for key, value in saved.state_dict()["optimizer"].items():
            assert torch.equal(torch.as_tensor(state["optimizer"][key]), torch.as_tensor(value))
    pair.fit(motor, code, torch.Generator().manual_seed(3))
    again = model_pair(ModelsConfig(optimizer=optimizer, lr=1e-3))
    again.forward.load_state_dict(pair.forward.state_dict())
    again.inverse.load_state_dict(pair.inverse.state_dict())
    for p in (pair, again):
        p.fit(motor, code, torch.Generator().manual_seed(4))
    assert torch.equal(again.flat, pair.flat)


def test_batched_path_falls_back_to_element_wise_kernels_and_says_so(monkeypatch):
    monkeypatch.setattr(batched, "fused_kernels_available", lambda: False)
    pair = model_pair(ModelsConfig(optimizer="adam", lr=1e-3))
    assert pair.kernels == "element-wise" and pair.describe() == "batched, element-wise optimiser kernels"


def test_the_default_fit_path_is_batched_on_fused_kernels():
    """torch 2.13's CPU build has the fused optimiser kernels, so the default takes them."""
    assert model_pair(ModelsConfig()).describe() == "batched, fused optimiser kernels"


def test_fused_state_round_trips():
    torch.manual_seed(0)
    adam = ModelsConfig(optimizer="adam", lr=1e-3)
    first = FusedMLP(forward_model(), adam)
    inputs, targets = torch.rand(48, 2), torch.randn(48, LATENT_SIZE)
    first.fit(inputs, targets, torch.Generator().manual_seed(0))
    second = FusedMLP(forward_model(), adam)
    second.load_state_dict(first.state_dict())
    for model in (first, second):
        model.fit(inputs, targets, torch.Generator().manual_seed(1))
    torch.testing.assert_close(second.flat, first.flat, rtol=0, atol=0)


def test_cae_training_checkpoints_each_epoch_and_resumes(tmp_path):
    from agent.networks.cae_train import CAETrainConfig, train_cae

    rng = np.random.default_rng(6)
    gray = (rng.random((40, 64, 64)) * np.linspace(0, 255, 64)).astype(np.uint8)  # learnable gradients
    first = train_cae(gray, CAETrainConfig(epochs=1, batch_size=8), tmp_path, progress=False)
    assert [h["epoch"] for h in first["history"]] == [1]
    resumed = train_cae(gray, CAETrainConfig(epochs=2, batch_size=8), tmp_path, progress=False)
    assert [h["epoch"] for h in resumed["history"]] == [1, 2]
    assert resumed["history"][0] == first["history"][0], "epoch 1 was not redone"
    assert load_cae(tmp_path / "cae.pt", "fast").preset == "fast"
    with pytest.raises(ValueError, match="same settings to resume"):
        train_cae(gray, CAETrainConfig(epochs=2, batch_size=4), tmp_path, progress=False)
    other_bed = gray[::-1].copy()  # as many images, other content
    with pytest.raises(ValueError, match="on other images"):
        train_cae(other_bed, CAETrainConfig(epochs=3, batch_size=8), tmp_path, progress=False)


def test_the_cached_cae_is_keyed_by_the_images_content_not_their_path(tmp_path, monkeypatch):
    """An image set rewritten in place (another bed, same file name) gets a CAE of its own."""
    from agent.runs.data import ImageSet, load_images, save_images
    from agent.runs.run_inputs import trained_cae

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    rng = np.random.default_rng(3)
    path = tmp_path / "bed.npz"
    config = with_overrides(
        RunConfig(), {"data.images": str(path), "cae.epochs": 1, "cae.batch_size": 8, "cae.preset": "fast"}
    )
    for _bed in range(2):
        positions = rng.uniform(0, 750, (24, 2))
        save_images(path, ImageSet(positions, rng.integers(0, 255, (24, 64, 64), dtype=np.uint8)))
        trained_cae(config, load_images(path), progress=False)
    assert len([p for p in (tmp_path / "cache" / "agent" / "cae").iterdir() if p.is_dir()]) == 2
