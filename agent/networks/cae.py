"""The convolutional autoencoder that turns 64x64 grayscale images into 32-d codes.

Two presets, both with a 32-d linear latent code:

- ``paper``: the architecture of the paper (about 1 GMAC per image), for GPUs or patience.
- ``fast``: a strided-convolution encoder and transposed-convolution decoder (a few MMAC
  per image) that trains on a few thousand images in a minute or two on a 2-core CPU.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from agent.checkpoint import load_checkpoint
from agent.networks.precision import autocast_in, cae_precision, synchronize

LATENT_SIZE = 32
IMAGE_SIZE = 64
PRESETS = ("paper", "fast")
CHECKPOINT_FORMAT = "lettuce-agent-cae"


def _paper_encoder() -> nn.Sequential:
    layers: list[nn.Module] = []
    channels = 1
    for width in (256, 128, 128):
        layers += [nn.Conv2d(channels, width, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2)]
        channels = width
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(8 * 8 * 128, LATENT_SIZE))


def _paper_decoder() -> nn.Sequential:
    layers: list[nn.Module] = [nn.Linear(LATENT_SIZE, 64), nn.ReLU(), nn.Unflatten(1, (1, 8, 8))]
    channels = 1
    for width in (32, 128, 512):
        layers += [nn.Conv2d(channels, width, 3, padding=1), nn.ReLU(), nn.Upsample(scale_factor=2)]
        channels = width
    return nn.Sequential(*layers, nn.Conv2d(channels, 1, 3, padding=1), nn.Sigmoid())


def _fast_encoder() -> nn.Sequential:
    layers: list[nn.Module] = []
    channels = 1
    for width in (16, 32, 64):
        layers += [nn.Conv2d(channels, width, 3, stride=2, padding=1), nn.ReLU()]
        channels = width
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(8 * 8 * 64, LATENT_SIZE))


def _fast_decoder() -> nn.Sequential:
    layers: list[nn.Module] = [nn.Linear(LATENT_SIZE, 8 * 8 * 64), nn.ReLU(), nn.Unflatten(1, (64, 8, 8))]
    channels = 64
    for width in (32, 16, 8):
        layers += [nn.ConvTranspose2d(channels, width, 4, stride=2, padding=1), nn.ReLU()]
        channels = width
    return nn.Sequential(*layers, nn.Conv2d(channels, 1, 3, padding=1), nn.Sigmoid())


_BUILDERS = {"paper": (_paper_encoder, _paper_decoder), "fast": (_fast_encoder, _fast_decoder)}


class CAE(nn.Module):
    """Encoder to a 32-d code and decoder back to a (1, 64, 64) image in [0, 1]."""

    checkpoint_path: Path | None  # the file it was loaded from (None: built in this process)

    def __init__(self, preset: str = "fast") -> None:
        super().__init__()
        if preset not in PRESETS:
            raise ValueError(f"CAE preset {preset!r} is unknown; choose one of {', '.join(PRESETS)}")
        self.preset = preset
        self.trained_on: dict = {}  # train settings and image count, when loaded from training
        make_encoder, make_decoder = _BUILDERS[preset]
        self.encoder = make_encoder()
        self.decoder = make_decoder()

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder(images))

    @torch.inference_mode()
    def encode(self, gray: np.ndarray, batch_size: int = 256) -> np.ndarray:
        """Codes (N, 32) float32 of uint8 images (N, 64, 64).

        Runs channels_last in the precision chosen for this machine (agent.networks.precision):
        bf16 autocast where it is faster than float32.
        """
        device = next(self.parameters()).device
        codes = []
        for start in range(0, len(gray), batch_size):
            with autocast(device, self.preset):
                code = self.encoder(to_tensor(gray[start : start + batch_size], device))
            codes.append(code.float().cpu())
        if not codes:
            return np.zeros((0, LATENT_SIZE), np.float32)
        return torch.cat(codes).numpy()

    @torch.inference_mode()
    def decode(self, codes: np.ndarray) -> np.ndarray:
        """Images (N, 64, 64) uint8 decoded from codes (N, 32)."""
        device = next(self.parameters()).device
        images = self.decoder(torch.as_tensor(np.asarray(codes), dtype=torch.float32, device=device))
        return (images[:, 0].clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()

    @torch.inference_mode()
    def reconstruct(self, gray: np.ndarray) -> np.ndarray:
        """Decoded images (N, 64, 64) float32 in [0, 1]."""
        device = next(self.parameters()).device
        return self(to_tensor(gray, device))[:, 0].float().cpu().numpy()


def to_tensor(gray: np.ndarray, device: torch.device | str = "cpu") -> torch.Tensor:
    """uint8 (N, 64, 64) -> float32 (N, 1, 64, 64) in [0, 1]."""
    if gray.ndim != 3 or gray.shape[1:] != (IMAGE_SIZE, IMAGE_SIZE):
        raise ValueError(
            f"images have shape {gray.shape}; the CAE takes (N, {IMAGE_SIZE}, {IMAGE_SIZE}) grayscale"
        )
    tensor = torch.from_numpy(np.ascontiguousarray(gray)).to(device).unsqueeze(1).float().div_(255.0)
    return tensor.contiguous(memory_format=torch.channels_last)


def autocast(device: torch.device | str, preset: str) -> torch.autocast:
    """Autocast on ``device`` in the precision chosen for ``preset`` here (agent.networks.precision)."""
    return autocast_in(cae_precision(device, preset, training_speed), device)


def training_speed(
    precision: str, preset: str, device: str = "cpu", steps: int = 3, batch: int = 4, budget_s: float = 0.5
) -> float:
    """Images/s of Adam steps on the MSE of a ``preset`` CAE in ``precision``: a warm-up step,
    then ``steps`` timed ones, or fewer (at least one) once they took ``budget_s``.

    A step of the paper's CAE in bf16 on a CPU without bf16 units takes seconds per image,
    hence the small batch and the budget."""
    with torch.inference_mode(False), torch.enable_grad():  # also when first asked from an encode
        return _timed_steps(precision, preset, device, steps, batch, budget_s)


def _timed_steps(precision: str, preset: str, device: str, steps: int, batch: int, budget_s: float) -> float:
    model = CAE(preset).to(device, memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters())
    gray = np.random.default_rng(0).integers(0, 256, (batch, 64, 64), dtype=np.uint8)
    images = to_tensor(gray, device)
    timed, started = 0, 0.0
    for step in range(steps + 1):
        if step == 1:
            synchronize(device)
            started = time.perf_counter()
        elif step > 1 and time.perf_counter() - started > budget_s:
            break
        with autocast_in(precision, device):
            loss = torch.nn.functional.mse_loss(model(images).float(), images)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        timed = step
    synchronize(device)
    return timed * batch / (time.perf_counter() - started)


def default_preset() -> str:
    """``paper`` with CUDA, ``fast`` without."""
    return "paper" if torch.cuda.is_available() else "fast"


def load_cae(path: Path, preset: str | None = None, device: str = "cpu") -> CAE:
    """A trained CAE from a checkpoint written by :func:`agent.networks.cae_train.train_cae`.

    Raises ValueError naming the file for a corrupt file, another kind of checkpoint,
    or (when ``preset`` is given) a checkpoint of another preset.
    """
    state = load_checkpoint(Path(path), CHECKPOINT_FORMAT, "lettuce-agent train-cae")
    if preset is not None and state["preset"] != preset:
        raise ValueError(
            f"CAE checkpoint {path} holds the {state['preset']!r} preset, not {preset!r}; "
            f"set cae.preset = {state['preset']!r} or train a {preset!r} CAE with lettuce-agent train-cae"
        )
    model = CAE(state["preset"])
    model.load_state_dict(state["model"])
    model.trained_on = {key: state[key] for key in ("train_config", "images") if key in state}
    model.checkpoint_path = Path(path).resolve()
    return model.to(device, memory_format=torch.channels_last).eval()
