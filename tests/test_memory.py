"""The episodic memory and the fit batches follow the paper."""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.networks.cae import LATENT_SIZE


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
    flat = np.concatenate([m[:, 0] for batch in batches for m, _, _ in batch])
    np.testing.assert_array_equal(flat, np.arange(64))  # every sample in exactly one batch, in order
    assert len(batcher.motor) == sum(sizes) - 64


def test_sliding_window_fits_on_the_last_16_after_each_observation():
    batcher = FitBatcher(16, "sliding")
    assert batcher.push(*samples(10)) == []
    (first,) = batcher.push(*samples(10, 10))
    np.testing.assert_array_equal(first[0][:, 0], np.arange(4, 20))
    (second,) = batcher.push(*samples(1, 20))
    np.testing.assert_array_equal(second[0][:, 0], np.arange(5, 21))
