"""Image sets with known positions: the CAE's training images, the goals and the test set.

An image set comes from a scan store (the replay's), an ``.npz`` with ``positions_mm`` and
``gray`` (and optionally ``depth``), or is rendered with ``render_at`` over a grid
(:func:`render_grid`) and cached.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agent.checkpoint import load_npz, save_npz
from agent.learner.simulator import Simulator
from agent.networks.cae import IMAGE_SIZE


@dataclass
class ImageSet:
    """Grayscale images (N, H, W) uint8 and the (N, 2) camera positions in mm they were taken at;
    optionally depth images (N, H, W) float32 in metres."""

    positions_mm: np.ndarray
    gray: np.ndarray
    depth: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.gray)

    def channels(self) -> dict[str, np.ndarray]:
        """The images by channel: gray, and depth when the set has it."""
        return {"gray": self.gray} | ({"depth": self.depth} if self.depth is not None else {})


def render_grid(sim: Simulator, spacing_mm: float, progress: bool = True) -> ImageSet:
    """One image at every point of a square grid over the workspace, ``spacing_mm`` apart (with
    depth too when ``sim`` renders it)."""
    points = grid_points(sim.workspace_mm, spacing_mm)
    rendered = [
        sim.render_at(x, y).images
        for x, y in tqdm(points, desc="render grid", unit="img", disable=not progress)
    ]
    gray = np.stack([images["gray"][0] for images in rendered])
    depth = np.stack([images["depth"][0] for images in rendered]) if "depth" in rendered[0] else None
    return ImageSet(points, gray, depth)


def grid_points(workspace_mm: tuple[float, float], spacing_mm: float) -> np.ndarray:
    """(N, 2) points of a square grid over the workspace ``(low, high)``, ``spacing_mm`` apart, y-major."""
    low, high = workspace_mm
    if not 0 < spacing_mm <= high - low:
        raise ValueError(f"grid spacing {spacing_mm} mm must be in (0, {high - low:g}]")
    axis = np.arange(low, high + 1e-9, spacing_mm)
    return np.array([(x, y) for y in axis for x in axis])


def save_images(path: Path, images: ImageSet) -> None:
    save_npz(path, {"positions_mm": images.positions_mm} | images.channels())


def load_images(path: Path) -> ImageSet:
    """An image set from an ``.npz`` with ``gray`` (N, 64, 64) uint8 (the CAE's input size),
    ``positions_mm`` (N, 2) and optionally ``depth`` (N, 64, 64) in metres."""
    arrays = load_npz(
        path,
        "the agent needs 64x64 grayscale images ('gray') with the camera position of each in mm "
        "('positions_mm'), as `numpy.savez` arrays; or give a `lettuce-mj scan` store instead",
        ("gray", "positions_mm"),
        optional=("depth",),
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
    depth = arrays.get("depth")
    if depth is not None and depth.shape != gray.shape:
        raise ValueError(f"image set {path}: 'depth' is {depth.shape}, expected {gray.shape} as 'gray'")
    return ImageSet(positions.astype(np.float64), gray, None if depth is None else depth.astype(np.float32))
