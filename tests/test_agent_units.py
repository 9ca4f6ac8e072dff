"""The agent's parts pin the paper's semantics: networks, memory, interest model, config."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agent.learner.goals import choose_goals
from agent.learner.interest import InterestModel
from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.networks.cae import CAE, LATENT_SIZE, load_cae
from agent.networks.fused import FusedMLP
from agent.networks.models import OnlineModel, forward_model, inverse_model
from agent.runs.checkpoint import save_torch
from agent.runs.config import (
    InterestConfig,
    ModelsConfig,
    RunConfig,
    config_from_dict,
    load_config,
    to_toml,
    with_overrides,
)
from agent.runs.data import load_images


def parameters(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# Networks -------------------------------------------------------------------------------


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


def test_cae_checkpoint_errors_name_the_file(tmp_path):
    good = tmp_path / "cae.pt"
    save_torch(good, {"format": "lettuce-agent-cae", "preset": "fast", "model": CAE("fast").state_dict()})
    assert load_cae(good, "fast").preset == "fast"
    with pytest.raises(ValueError, match=r"holds the 'fast' preset, not 'paper'"):
        load_cae(good, "paper")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupt.pt is corrupt"):
        load_cae(corrupt)
    other = tmp_path / "other.pt"
    save_torch(other, {"weights": 1})
    with pytest.raises(ValueError, match="not a lettuce-agent-cae checkpoint"):
        load_cae(other)
    with pytest.raises(FileNotFoundError, match="train-cae"):
        load_cae(tmp_path / "missing.pt")


def test_a_flipped_bit_in_a_checkpoint_is_refused(tmp_path):
    good = tmp_path / "cae.pt"
    model = CAE("fast").state_dict()
    save_torch(good, {"format": "lettuce-agent-cae", "preset": "fast", "model": model})
    data = bytearray(good.read_bytes())
    data[len(data) // 2] ^= 0x10  # inside the weights, far from the zip's headers
    flipped = tmp_path / "flipped.pt"
    flipped.write_bytes(bytes(data))
    loaded = torch.load(flipped, weights_only=False)  # torch itself does not notice
    assert any(not torch.equal(loaded["model"][k], model[k]) for k in model)
    with pytest.raises(ValueError, match="flipped.pt is corrupt"):
        load_cae(flipped)


class _Payload:
    """Unpickling this makes a directory: what a hostile checkpoint could do instead."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        import os

        return os.mkdir, (self.marker,)


def test_a_checkpoint_that_carries_code_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "payload-ran"
    path = tmp_path / "cae.pt"
    save_torch(path, {"format": "lettuce-agent-cae", "preset": "fast", "payload": _Payload(marker)})
    with pytest.raises(ValueError, match="cae.pt holds objects other than tensors and arrays"):
        load_cae(path)
    assert not marker.exists(), "the payload must not have run"


def test_a_dataset_without_positions_is_rejected(tmp_path):
    path = tmp_path / "images.npz"
    np.savez(path, gray=np.zeros((4, 64, 64), np.uint8))
    with pytest.raises(ValueError, match=r"images.npz has no 'positions_mm'"):
        load_images(path)


# Episodic memory --------------------------------------------------------------------------


def samples(count: int, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
    motor = np.arange(start, start + count, dtype=np.float32)[:, None].repeat(2, 1)
    return motor, np.zeros((count, LATENT_SIZE), np.float32)


def test_memory_fills_first_then_replaces_with_p_em_per_element():
    rng = np.random.default_rng(0)
    memory = EpisodicMemory(capacity=20 * 16, p_em=0.1)
    assert memory.add(*samples(320), rng) == 320
    assert memory.size == 320
    np.testing.assert_array_equal(memory.contents()[0][:, 0], np.arange(320))
    # Full: each new sample replaces each element with probability p_em.
    written = [memory.add(*samples(1, 1000 + i), rng) for i in range(2000)]
    assert np.mean(written) == pytest.approx(0.1 * 320, rel=0.03)
    assert memory.size == 320
    values, counts = np.unique(memory.contents()[0][:, 0], return_counts=True)
    assert counts.max() > 1, "replacement by one sample produces duplicates"
    assert values.min() >= 1000 + 2000 - 200, "old samples are replaced"


def test_one_slot_replacement_changes_at_most_one_element_per_sample():
    """The authors' rule: with probability p_em a new sample overwrites one random element."""
    rng = np.random.default_rng(0)
    memory = EpisodicMemory(capacity=320, p_em=0.1, replacement="one-slot")
    memory.add(*samples(320), rng)
    before = memory.contents()[0][:, 0].copy()
    written = [memory.add(*samples(1, 1000 + i), rng) for i in range(2000)]
    assert set(written) == {0, 1}
    assert np.mean(written) == pytest.approx(0.1, abs=0.02)
    after = memory.contents()[0][:, 0]
    replaced = after != before
    assert 0.3 < replaced.mean() < 0.6, "about 1 - exp(-200 / 320) of the slots were overwritten"
    assert np.all(after[~replaced] == before[~replaced])
    always = EpisodicMemory(capacity=4, p_em=1.0, replacement="one-slot")
    always.add(*samples(4), rng)
    assert always.add(*samples(1, 99), rng) == 1
    assert np.count_nonzero(always.contents()[0][:, 0] == 99) == 1


def test_memory_of_size_zero_stores_nothing():
    memory = EpisodicMemory(capacity=0, p_em=0.1)
    assert memory.add(*samples(16), np.random.default_rng(0)) == 0
    assert memory.size == 0 and memory.contents()[0].shape == (0, 2)


def test_a_fit_batch_every_16_new_samples():
    batcher = FitBatcher(16, "paper")
    sizes = [5, 7, 3, 20, 1, 30]
    batches = [batcher.push(*samples(n, sum(sizes[:i]))) for i, n in enumerate(sizes)]
    assert [len(b) for b in batches] == [0, 0, 0, 2, 0, 2]
    flat = np.concatenate([m[:, 0] for batch in batches for m, _ in batch])
    np.testing.assert_array_equal(flat, np.arange(64))  # every sample in exactly one batch, in order
    assert len(batcher.motor) == sum(sizes) - 64


def test_sliding_window_fits_on_the_last_16_after_each_observation():
    batcher = FitBatcher(16, "sliding")
    assert batcher.push(*samples(10)) == []
    (first,) = batcher.push(*samples(10, 10))
    np.testing.assert_array_equal(first[0][:, 0], np.arange(4, 20))
    (second,) = batcher.push(*samples(1, 20))
    np.testing.assert_array_equal(second[0][:, 0], np.arange(5, 21))


# Interest model ---------------------------------------------------------------------------


def test_learning_progress_formula_with_gain_decay_and_floor():
    paper = InterestModel(3)
    paper.update(0, 0.5)
    assert paper.lp[0] == pytest.approx(np.tanh(0.5))  # previous PE of a goal starts at 0
    paper.update(0, 0.2)
    assert paper.lp[0] == pytest.approx(np.tanh(0.3))
    paper.update(1, 0.4)
    assert paper.lp[0] == pytest.approx(np.tanh(0.3)), "no decay in the paper"

    authors = InterestModel(3, InterestConfig(gain=2.0, decay=0.9, floor=0.01))
    authors.update(0, 0.5)
    authors.update(1, 0.1)
    assert authors.lp[0] == pytest.approx(0.9 * np.tanh(1.0))
    assert authors.lp[1] == pytest.approx(np.tanh(0.2))
    authors.update(2, 0.002)  # tanh(0.004) < floor
    assert authors.lp[2] == 0.0
    for _ in range(60):
        authors.update(2, 0.0)
    assert authors.lp[0] == 0.0, "decayed below the floor"


def test_first_goal_and_all_zero_lp_are_random():
    rng = np.random.default_rng(1)
    model = InterestModel(9, InterestConfig(p_random_goal=0.0))
    assert all(model.choose_goal(rng)[1] for _ in range(50))
    assert len({model.choose_goal(rng)[0] for _ in range(200)}) == 9
    model.update(4, 0.0)  # attempted, but LP still all 0
    assert model.choose_goal(rng)[1]
    model.update(4, 0.7)
    assert model.choose_goal(rng) == (4, False)


def test_goal_choice_is_greedy_with_15_percent_random():
    rng = np.random.default_rng(2)
    model = InterestModel(9)
    model.update(3, 0.8)
    draws = [model.choose_goal(rng) for _ in range(10_000)]
    random_share = np.mean([r for _, r in draws])
    assert random_share == pytest.approx(0.15, abs=0.02)
    greedy = [g for g, r in draws if not r]
    assert set(greedy) == {3}
    uniform = np.bincount([g for g, r in draws if r], minlength=9)
    assert uniform.min() > 0.5 * uniform.mean()


def test_random_commands_noise_and_clamping():
    rng = np.random.default_rng(3)
    model = InterestModel(9)
    predicted = np.array([0.5, 0.99])
    draws = [model.command(predicted, rng) for _ in range(10_000)]
    assert np.mean([r for _, r in draws]) == pytest.approx(0.30, abs=0.02)
    noisy = np.array([c for c, r in draws if not r])
    assert noisy[:, 0].std() == pytest.approx(0.02, rel=0.05)
    assert noisy.max() <= 1.0 and (noisy[:, 1] == 1.0).any(), "clamped to the workspace"
    uniform = np.array([c for c, r in draws if r])
    assert uniform.min() >= 0 and uniform.max() <= 1 and uniform.mean() == pytest.approx(0.5, abs=0.02)


# Goals ------------------------------------------------------------------------------------


@pytest.mark.parametrize("strategy", ["dataset", "kmeans", "som"])
def test_goal_strategies_give_nine_distinct_images(strategy):
    codes = np.random.default_rng(4).normal(size=(200, LATENT_SIZE))
    goals = choose_goals(codes, 9, strategy, np.random.default_rng(5))
    assert len(set(goals.tolist())) == 9 and goals.max() < 200
    again = choose_goals(codes, 9, strategy, np.random.default_rng(5))
    np.testing.assert_array_equal(goals, again)


# Config -----------------------------------------------------------------------------------


def test_paper_config_is_the_default_and_round_trips(tmp_path):
    assert load_config("paper") == RunConfig()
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
    ],
)
def test_bad_config_values_name_the_field(values, message):
    with pytest.raises(ValueError, match=message):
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


def test_cae_training_checkpoints_each_epoch_and_resumes(tmp_path):
    from agent.networks.cae_train import CAETrainConfig, train_cae

    rng = np.random.default_rng(6)
    gray = (rng.random((40, 64, 64)) * np.linspace(0, 255, 64)).astype(np.uint8)  # learnable gradients
    first = train_cae(gray, CAETrainConfig(epochs=1, batch_size=8), tmp_path, progress=False)
    assert (tmp_path / "reconstruction.png").stat().st_size > 1000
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
