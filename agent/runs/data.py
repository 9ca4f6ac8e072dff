"""Image sets with known positions: the CAE's training images, the goals and the test set.

An image set comes from a scan store (the replay's), an ``.npz`` with ``positions_mm`` and
``gray``, or is rendered with ``render_at`` over a grid (:func:`render_grid`) and cached.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agent.learner.simulator import Simulator
from agent.networks.cae import IMAGE_SIZE
from agent.runs.checkpoint import load_npz, save_npz


@dataclass
class ImageSet:
    """Grayscale images (N, H, W) uint8 and the (N, 2) camera positions in mm they were taken at."""

    positions_mm: np.ndarray
    gray: np.ndarray

    def __len__(self) -> int:
        return len(self.gray)


def render_grid(sim: Simulator, spacing_mm: float, progress: bool = True) -> ImageSet:
    """One image at every point of a square grid over the workspace, ``spacing_mm`` apart."""
    low, high = sim.workspace_mm
    if not 0 < spacing_mm <= high - low:
        raise ValueError(f"grid spacing {spacing_mm} mm must be in (0, {high - low:g}]")
    axis = np.arange(low, high + 1e-9, spacing_mm)
    points = np.array([(x, y) for y in axis for x in axis])
    gray = [
        sim.render_at(x, y).gray[0]
        for x, y in tqdm(points, desc="render grid", unit="img", disable=not progress)
    ]
    return ImageSet(points, np.stack(gray))


def save_images(path: Path, images: ImageSet) -> None:
    save_npz(path, {"positions_mm": images.positions_mm, "gray": images.gray})


def load_images(path: Path) -> ImageSet:
    """An image set from an ``.npz`` with ``gray`` (N, 64, 64) uint8 (the CAE's input size) and
    ``positions_mm`` (N, 2)."""
    arrays = load_npz(
        path,
        "the agent needs 64x64 grayscale images ('gray') with the camera position of each in mm "
        "('positions_mm'), as `numpy.savez` arrays; or give a `lettuce-mj scan` store instead",
        ("gray", "positions_mm"),
    )
    gray, positions = arrays["gray"], arrays["positions_mm"]
    size = IMAGE_SIZE
    if gray.ndim != 3 or gray.shape[1:] != (size, size) or gray.dtype != np.uint8:
        raise ValueError(
            f"image set {path}: 'gray' is {gray.dtype} {gray.shape}, expected uint8 (N, {size}, {size})"
        )
    if positions.shape != (len(gray), 2) or not np.all(np.isfinite(positions)):
        raise ValueError(
            f"image set {path}: 'positions_mm' is {positions.shape}, expected finite ({len(gray)}, 2)"
        )
    return ImageSet(positions.astype(np.float64), gray)
