"""Offline CAE training: Adam on MSE, held-out split by seed, a checkpoint per epoch, resume."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from agent.checkpoint import load_checkpoint, save_json, save_torch
from agent.networks.cae import CAE, CHECKPOINT_FORMAT, PRESETS, autocast, to_tensor
from lettuce_mj.files import arrays_sha256


@dataclass(frozen=True)
class CAETrainConfig:
    """How a CAE is trained offline (paper: 50 epochs, batch 16, Adam)."""

    preset: str = "fast"
    """Architecture: ``paper`` (the paper's, ~1 GMAC/image) or ``fast`` (light CPU preset)."""
    epochs: int = 50
    """Passes over the training images."""
    batch_size: int = 16
    """Images per Adam step."""
    lr: float = 1e-3
    """Adam learning rate (Keras' default, which the paper used)."""
    held_out: float = 0.1
    """Fraction of the images kept out of training to measure reconstruction MSE."""
    seed: int = 0
    """Seed of the split, the initial weights and the shuffling."""

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"--preset {self.preset!r} is unknown; choose one of {', '.join(PRESETS)}")
        for name in ("epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} = {getattr(self, name)} must be >= 1")
        if not 0 < self.held_out < 1:
            raise ValueError(f"--held-out = {self.held_out} must be between 0 and 1 (exclusive)")
        if not self.lr > 0:
            raise ValueError(f"--lr = {self.lr} must be > 0")


def split(count: int, held_out: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) image indices, a seeded permutation of ``range(count)``."""
    order = np.random.default_rng(seed).permutation(count)
    n_held = max(1, round(count * held_out))
    return np.sort(order[n_held:]), np.sort(order[:n_held])


def held_out_of(cae: CAE, count: int) -> np.ndarray:
    """Indices of the images (of a set of ``count``) that ``cae`` was not trained on."""
    info = cae.trained_on
    if info.get("images") != count:
        raise ValueError(
            f"data.test_from = 'cae-held-out' needs a CAE trained by lettuce-agent on this image set of "
            f"{count} images (this one: {info.get('images', 'unknown')}); use data.test_from = 'all'"
        )
    return split(count, info["train_config"]["held_out"], info["train_config"]["seed"])[1]


def held_out_mse(model: CAE, gray: np.ndarray) -> float:
    """Mean squared reconstruction error per pixel, images scaled to [0, 1]."""
    decoded = np.concatenate([model.reconstruct(gray[i : i + 256]) for i in range(0, len(gray), 256)])
    return float(np.mean((decoded - gray.astype(np.float32) / 255.0) ** 2))


def reconstruction_step(model: CAE, optimizer: torch.optim.Optimizer, gray: np.ndarray) -> float:
    """One optimiser step on the mean squared reconstruction error of uint8 images (N, 64, 64)
    (in the precision the encoder runs in); returns the batch's loss before the step."""
    device = next(model.parameters()).device
    batch = to_tensor(gray, device)
    with autocast(device, model.preset):
        loss = torch.nn.functional.mse_loss(model(batch).float(), batch)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return loss.item()


def train_cae(
    gray: np.ndarray, config: CAETrainConfig, out_dir: Path, resume: bool = True, progress: bool = True
) -> dict:
    """Train a CAE on uint8 images (N, 64, 64); write ``cae.pt`` each epoch and a summary.

    With ``resume``, a ``cae.pt`` in ``out_dir`` trained with the same settings (the number
    of epochs aside) on as many images continues from its last epoch. Returns the summary
    (also written as ``cae_summary.json``).
    """
    out_dir = Path(out_dir)
    path = out_dir / "cae.pt"
    if len(gray) < 2:
        raise ValueError(f"{len(gray)} training images; the CAE needs at least 2")
    device = "cuda" if torch.cuda.is_available() else "cpu"
    train_idx, held_idx = split(len(gray), config.held_out, config.seed)
    torch.manual_seed(config.seed)
    model = CAE(config.preset).to(device, memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    shuffle = torch.Generator().manual_seed(config.seed)
    images_sha256 = arrays_sha256(gray)
    start_epoch, history = 0, []
    if resume and path.exists():
        state = load_checkpoint(path, CHECKPOINT_FORMAT, "lettuce-agent train-cae")
        settings = asdict(config) | {"epochs": state["train_config"]["epochs"]}
        if "images_sha256" not in state:
            raise ValueError(
                f"{path} predates content digests of its training images, so it cannot be checked "
                "against these; use another output folder, or delete it to train again"
            )
        if state["images_sha256"] != images_sha256:
            raise ValueError(
                f"{path} was trained on other images ({state['images']} images, content digest "
                f"{str(state.get('images_sha256'))[:12]}, these {images_sha256[:12]}); "
                "use another output folder for another image set"
            )
        same = state["train_config"] == settings and state["images"] == len(gray)
        if not same or state["epoch"] > config.epochs:
            raise ValueError(
                f"{path} was trained {state['epoch']} epochs with {state['train_config']} on "
                f"{state['images']} images; use another output folder, or the same settings to resume"
            )
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        shuffle.set_state(state["shuffle_state"])
        start_epoch, history = state["epoch"], state["history"]
    bar = tqdm(
        total=config.epochs * len(train_idx),
        initial=start_epoch * len(train_idx),
        unit="img",
        desc=f"CAE {config.preset}",
        disable=not progress,
    )
    for epoch in range(start_epoch, config.epochs):
        model.train()
        order = train_idx[torch.randperm(len(train_idx), generator=shuffle).numpy()]
        total = 0.0
        for start in range(0, len(order), config.batch_size):
            batch = gray[order[start : start + config.batch_size]]
            total += reconstruction_step(model, optimizer, batch) * len(batch)
            bar.update(len(batch))
        model.eval()
        history.append(
            {
                "epoch": epoch + 1,
                "train_mse": total / len(order),
                "held_out_mse": held_out_mse(model, gray[held_idx]),
            }
        )
        bar.set_postfix(held_out_mse=f"{history[-1]['held_out_mse']:.5f}")
        save_torch(
            path,
            {
                "format": CHECKPOINT_FORMAT,
                "preset": config.preset,
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict(),
                "shuffle_state": shuffle.get_state(),
                "epoch": epoch + 1,
                "history": history,
                "train_config": asdict(config),
                "images": len(gray),
                "images_sha256": images_sha256,
            },
        )
    bar.close()
    model.eval()
    summary = {
        "preset": config.preset,
        "epochs": config.epochs,
        "train_images": len(train_idx),
        "held_out_images": len(held_idx),
        "held_out_mse": held_out_mse(model, gray[held_idx]),
        "history": history,
        "checkpoint": str(path),
    }
    save_json(out_dir / "cae_summary.json", summary)
    return summary
