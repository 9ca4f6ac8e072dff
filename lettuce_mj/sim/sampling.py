"""How a gantry samples a move, without MuJoCo: the sampling settings and the samples.

Shared by the live :class:`~lettuce_mj.sim.gantry.Gantry` and the recorded-grid
:class:`~lettuce_mj.datasets.replay.ReplaySimulator`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

MAX_IMAGE_SIDE = 4096  # pixels; beyond this offscreen buffers fail on common GL drivers


def check_image_size(name: str, size: object) -> None:
    """``size`` must be (height, width): two whole numbers in 1..MAX_IMAGE_SIDE."""
    if not (
        isinstance(size, tuple | list)
        and len(size) == 2
        and all(isinstance(side, int) and 1 <= side <= MAX_IMAGE_SIDE for side in size)
    ):
        raise ValueError(
            f"{name}={size!r}: give (height, width) as two whole numbers from 1 to {MAX_IMAGE_SIDE}"
        )


SampleMode = Literal["kinematic", "physics", "endpoint"]
Channel = Literal["gray", "rgb", "depth", "segmentation"]
SAMPLE_MODES = ("kinematic", "physics", "endpoint")
CHANNELS = ("gray", "rgb", "depth", "segmentation")


@dataclass(frozen=True)
class GantryConfig:
    """How moves are sampled and what each sample renders."""

    mode: SampleMode = "kinematic"
    """Sampling along a move: kinematic, physics or endpoint (see module docstring)."""
    spacing_mm: float = 100.0
    """Kinematic mode: distance between samples along the path, in mm."""
    sample_interval_s: float = 0.1
    """Physics mode: simulated time between samples, in seconds."""
    settle_tolerance_mm: float = 0.5
    """Physics mode: a move has settled when both axes are within this of the target."""
    max_move_s: float = 3.0
    """Physics mode: simulated-time limit of one move."""
    gray_size: tuple[int, int] = (64, 64)
    """(height, width) of the grayscale images."""
    rgb_size: tuple[int, int] = (256, 256)
    """(height, width) of the RGB images, when rendered."""
    channels: tuple[Channel, ...] = ("gray",)
    """What each sample renders. Depth and segmentation use ``gray_size``."""
    cull: bool = True
    """Skip drawing objects that cannot be in view (same pixels, fewer triangles)."""
    z_mm: float = 0.0
    """Height of the z carriage from home (0, the top of its travel; negative lowers the
    camera and narrows its view), in mm; held through every move."""

    def __post_init__(self) -> None:
        if self.mode not in SAMPLE_MODES:
            raise ValueError(f"mode={self.mode!r}; choose one of {', '.join(SAMPLE_MODES)}")
        unknown = set(self.channels) - set(CHANNELS)
        if unknown or not self.channels:
            raise ValueError(f"channels={self.channels!r}; choose from {', '.join(CHANNELS)}")
        for name in ("spacing_mm", "sample_interval_s", "settle_tolerance_mm", "max_move_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)} must be > 0")
        if not (np.isfinite(self.z_mm) and self.z_mm <= 0):
            raise ValueError(f"z_mm={self.z_mm}: z runs down from home, give 0 or a negative height in mm")
        check_image_size("gray_size", self.gray_size)
        check_image_size("rgb_size", self.rgb_size)


@dataclass
class MoveSamples:
    """Camera samples of one move, in path order. Positions are Grbl-style WPos in mm."""

    positions_mm: np.ndarray  # (N, 2) float64
    times_s: np.ndarray  # (N,) simulated time of each sample
    target_mm: np.ndarray  # (2,) the commanded target, after clipping
    clipped: bool  # True when the requested target was clamped into the workspace
    images: dict[str, np.ndarray] = field(default_factory=dict)  # channel -> (N, ...) array
    grid_index: np.ndarray | None = None  # replay only: (N,) index of each sample's recorded image

    @property
    def gray(self) -> np.ndarray:
        """(N, H, W) uint8."""
        return self.images["gray"]

    def __len__(self) -> int:
        return len(self.positions_mm)
