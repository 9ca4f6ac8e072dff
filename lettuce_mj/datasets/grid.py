"""Regular grids of gantry positions, and images held in memory with their positions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """A square grid of positions: ``low_mm, low_mm + spacing_mm, ...`` up to ``high_mm`` on x and y."""

    spacing_mm: float = 5.0
    low_mm: float = 0.0
    high_mm: float = 785.0

    def __post_init__(self) -> None:
        values = (self.spacing_mm, self.low_mm, self.high_mm)
        if not all(math.isfinite(v) for v in values) or self.spacing_mm <= 0 or self.high_mm < self.low_mm:
            raise ValueError(
                f"grid spacing {self.spacing_mm} mm over {self.low_mm}..{self.high_mm} mm is invalid; "
                "give a spacing > 0 and an extent with low <= high"
            )

    @property
    def axis_mm(self) -> np.ndarray:
        """Grid coordinates along x (and y), in mm; the last one is <= ``high_mm``."""
        count = math.floor((self.high_mm - self.low_mm) / self.spacing_mm + 1e-9) + 1
        return self.low_mm + self.spacing_mm * np.arange(count, dtype=np.float64)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        n = len(self.axis_mm)
        return n, n

    def __len__(self) -> int:
        ny, nx = self.shape
        return ny * nx

    def positions_mm(self) -> np.ndarray:
        """(N, 2) float64 positions in store order (y-major)."""
        y, x = np.meshgrid(self.axis_mm, self.axis_mm, indexing="ij")
        return np.stack([x.ravel(), y.ravel()], axis=1)

    def to_json(self) -> dict:
        return {
            "spacing_mm": self.spacing_mm,
            "extent_mm": [self.low_mm, self.high_mm],
            "shape": list(self.shape),
            "order": "y-major: index = iy * nx + ix",
        }


@dataclass
class GridImages:
    """Positions and images held in memory: what a replay or a training set consumes."""

    positions_mm: np.ndarray  # (N, 2) float64
    images: dict[str, np.ndarray]  # channel -> (N, ...) array

    @property
    def gray(self) -> np.ndarray:
        """(N, H, W) uint8."""
        return self.images["gray"]

    def __len__(self) -> int:
        return len(self.positions_mm)
