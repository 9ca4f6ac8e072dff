"""CAEs shipped inside the package, so that a run on the default bed needs no CAE training.

Each shipped CAE is a weights-only checkpoint (``NAME.pt``, loaded by the same validated
loader as any checkpoint) beside its metadata (``NAME.json``): the content digest of the image
set it was trained on, its training settings, the digest of the weights file, its held-out
MSE and the command that made it (``scripts/ship_cae.py``). A run uses one only when its
image set has that digest and its CAE settings are the same; ``cae.shipped = false`` turns
that off.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from agent.checkpoint import load_checkpoint, save_json, save_torch
from agent.networks.cae import CHECKPOINT_FORMAT
from agent.networks.cae_train import CAETrainConfig
from lettuce_mj.files import file_sha256

SHIPPED_CAE_DIR = Path(__file__).resolve().parent / "shipped"


@dataclass(frozen=True)
class ShippedCAE:
    """One shipped CAE: its weights file and what its metadata says it was trained on."""

    path: Path
    image_set_sha256: str
    train_config: dict
    weights_sha256: str

    def matches(self, image_set_sha256: str, train: CAETrainConfig) -> bool:
        return self.image_set_sha256 == image_set_sha256 and self.train_config == asdict(train)

    def checked_path(self) -> Path:
        """The weights file, once its bytes match the digest in the metadata."""
        if not self.path.is_file() or file_sha256(self.path) != self.weights_sha256:
            raise ValueError(
                f"the shipped CAE {self.path} is missing or damaged (its digest differs from "
                f"{self.path.with_suffix('.json').name}); reinstall lettuce-mj, or train one: set "
                "cae.shipped = false (or cae.checkpoint to a CAE file of your own where it names this one)"
            )
        return self.path


def shipped_caes(folder: Path | None = None) -> list[ShippedCAE]:
    """Every CAE shipped in ``folder`` (default: the package's), by name."""
    found = []
    for meta_path in sorted((folder or SHIPPED_CAE_DIR).glob("*.json")):
        meta = json.loads(meta_path.read_text())
        found.append(
            ShippedCAE(
                meta_path.with_suffix(".pt"),
                meta["image_set_sha256"],
                meta["train_config"],
                meta["weights_sha256"],
            )
        )
    return found


def find_shipped_cae(image_set_sha256: str, train: CAETrainConfig, folder: Path | None = None) -> Path | None:
    """The shipped CAE trained with ``train`` on the image set of that digest, if there is one."""
    for shipped in shipped_caes(folder):
        if shipped.matches(image_set_sha256, train):
            return shipped.checked_path()
    return None


def shipped_cae_mismatch(train: CAETrainConfig, folder: Path | None = None) -> str:
    """Why no shipped CAE serves a run whose settings are ``train`` when one has the same
    settings (it was trained on another image set), or ``""``."""
    for shipped in shipped_caes(folder):
        if shipped.train_config == asdict(train):
            return (
                f"; the CAE shipped with these settings ({shipped.path.name}) was trained on another "
                f"image set (content digest {shipped.image_set_sha256[:16]}): another bed or scan, "
                "or a renderer that draws other pixels"
            )
    return ""


def checkpoint_path(value: str) -> Path:
    """``cae.checkpoint`` as a file: a path, or the name of a CAE shipped in the package."""
    by_name = {shipped.path.stem: shipped for shipped in shipped_caes()}
    if not Path(value).exists() and value in by_name:
        return by_name[value].checked_path()
    return Path(value)


def is_shipped(checkpoint: Path, folder: Path | None = None) -> bool:
    return Path(checkpoint).resolve().parent == (folder or SHIPPED_CAE_DIR).resolve()


def ship_cae(checkpoint: Path, image_set_sha256: str, name: str, command: str, folder: Path) -> Path:
    """Write ``folder/NAME.pt``, the float32 weights of a ``train-cae`` checkpoint (no optimiser
    state), and ``folder/NAME.json``, its metadata; returns the weights file."""
    state = load_checkpoint(Path(checkpoint), CHECKPOINT_FORMAT, "lettuce-agent train-cae")
    if state["epoch"] != state["train_config"]["epochs"]:
        raise ValueError(
            f"{checkpoint} stopped at epoch {state['epoch']} of {state['train_config']['epochs']}; "
            "finish its training before shipping it"
        )
    weights = {
        "format": CHECKPOINT_FORMAT,
        "preset": state["preset"],
        "model": {key: tensor.float() for key, tensor in state["model"].items()},
        "epoch": state["epoch"],
        "history": state["history"],
        "train_config": state["train_config"],
        "images": state["images"],
        "images_sha256": state["images_sha256"],
    }
    path = Path(folder) / f"{name}.pt"
    save_torch(path, weights)
    save_json(
        path.with_suffix(".json"),
        {
            "image_set_sha256": image_set_sha256,
            "images": state["images"],
            "train_config": state["train_config"],
            "held_out_mse": state["history"][-1]["held_out_mse"],
            "weights_sha256": file_sha256(path),
            "command": command,
        },
    )
    return path
