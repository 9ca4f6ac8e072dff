"""Checkpoints and image sets refuse what is corrupt, foreign or unsafe, naming the file."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agent.checkpoint import save_torch
from agent.networks.cae import CAE, load_cae
from agent.runs.data import load_images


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
    with pytest.raises(ValueError, match=r"images.npz has no array 'positions_mm'"):
        load_images(path)


def test_a_checkpoint_holding_empty_arrays_loads(tmp_path):
    """A run checkpointed when its fit batcher had no waiting samples holds empty arrays,
    which pickle through ``bytes``: they must load, or that run could never be resumed."""
    from agent.checkpoint import load_checkpoint

    path = tmp_path / "checkpoint.pt"
    empty = {"motor": np.zeros((0, 2), np.float32), "code": np.zeros((0, 32), np.float32)}
    save_torch(path, {"format": "lettuce-agent-run", "batcher": empty})
    loaded = load_checkpoint(path, "lettuce-agent-run", "`lettuce-agent run`")
    assert loaded["batcher"]["code"].shape == (0, 32)
