"""The networks' config sections: the online fits of the forward and inverse models, and the CAE."""

from __future__ import annotations

from dataclasses import dataclass

from agent.config_checks import check_choice as _check_choice
from agent.config_checks import check_range as _check_range
from agent.networks.cae import PRESETS
from agent.networks.cae_train import CAETrainConfig


@dataclass(frozen=True)
class ModelsConfig:
    """Online fits of the forward and inverse models."""

    optimizer: str = "sgd"
    """``sgd`` (the paper: momentum SGD) or ``adam`` (torch's defaults: betas 0.9, 0.999)."""
    lr: float = 0.0014
    """Learning rate (paper SGD: 0.0014; Adam's usual 0.001)."""
    momentum: float = 0.8
    """SGD momentum (unused by Adam)."""
    nesterov: bool = False
    """Nesterov momentum (the authors' code used it; SGD only)."""
    implementation: str = "batched"
    """``batched``: both models stepped together (agent.networks.batched); ``fused``: each model
    on its own hand-written path (the default of earlier releases); ``autograd``: plain
    torch.optim steps. All compute the same fits, to float rounding (agent.networks.fit_paths)."""
    epochs: int = 2
    """Passes over the training data per fit (authors' code: 2)."""
    minibatch: int = 16
    """Minibatch size within a fit (authors' code: 16)."""

    def __post_init__(self) -> None:
        _check_choice("models", "optimizer", self.optimizer, ("sgd", "adam"))
        _check_choice("models", "implementation", self.implementation, ("batched", "fused", "autograd"))
        _check_range("models", "lr", self.lr, 1e-12)
        _check_range("models", "momentum", self.momentum, 0.0, 1.0)
        _check_range("models", "epochs", self.epochs, 1)
        _check_range("models", "minibatch", self.minibatch, 1)
        if self.nesterov and self.momentum == 0:
            raise ValueError("models.nesterov = true needs models.momentum > 0")


@dataclass(frozen=True)
class CAEConfig:
    """The image encoder: frozen (the paper) or trained during the run."""

    checkpoint: str = ""
    """A CAE checkpoint, or the name of one shipped in the package (agent/networks/shipped);
    empty uses (and if needed trains) one cached for the image set."""
    preset: str = "auto"
    """``paper``, ``fast``, or ``auto``: paper with CUDA, fast without, or whatever ``checkpoint`` holds."""
    epochs: int = CAETrainConfig.epochs
    """Training epochs when the CAE has to be trained (paper: 50)."""
    batch_size: int = CAETrainConfig.batch_size
    """Training batch when the CAE has to be trained (paper: 16)."""
    shipped: bool = True
    """Use the CAE shipped in the package (agent/networks/shipped) when it was trained on this
    very image set (the default bed's 5 mm scan) with these settings, instead of training one."""
    online: bool = False
    """Keep training the CAE during the run on what the camera sees (agent.learner.online_cae);
    the paper's CAE is frozen."""
    start: str = "pretrained"
    """The CAE's weights at the start: ``pretrained`` (the checkpoint or cached CAE above) or
    ``random`` (seeded random weights: frozen, a random-features baseline; online, a CAE
    that learns only from what the camera sees)."""
    online_steps: int = 1
    """``cae.online``: Adam steps on the CAE per fit of the forward and inverse models."""
    online_batch: int = 32
    """``cae.online``: images per step, drawn uniformly from the buffer."""
    online_lr: float = 0.001
    """``cae.online``: Adam learning rate."""
    online_buffer: int = 1024
    """``cae.online``: the buffer of the most recent camera images the CAE trains on."""
    online_reencode_every: int = 50
    """``cae.online``: iterations between re-encodings of the goal images and the images behind
    the episodic memory's codes with the current encoder."""

    def __post_init__(self) -> None:
        _check_choice("cae", "preset", self.preset, ("auto", *PRESETS))
        _check_range("cae", "epochs", self.epochs, 1)
        _check_range("cae", "batch_size", self.batch_size, 1)
        _check_choice("cae", "start", self.start, ("pretrained", "random"))
        _check_range("cae", "online_steps", self.online_steps, 1)
        _check_range("cae", "online_batch", self.online_batch, 1)
        _check_range("cae", "online_lr", self.online_lr, 1e-12)
        _check_range("cae", "online_buffer", self.online_buffer, 1)
        _check_range("cae", "online_reencode_every", self.online_reencode_every, 1)
        if self.start == "random" and self.checkpoint:
            raise ValueError(
                f"cae.checkpoint = {self.checkpoint!r} is unused with cae.start = 'random'; "
                "leave cae.checkpoint empty or set cae.start = 'pretrained'"
            )
