"""Regular grids of gantry positions, and images held in memory with their positions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """A grid of positions ``spacing_mm`` apart: ``low_mm`` up to ``high_mm`` on x, and ``y_low_mm``
    up to ``y_high_mm`` on y (by default the same as on x: a square grid)."""

    spacing_mm: float = 5.0
    low_mm: float = 0.0
    high_mm: float = 785.0
    y_low_mm: float | None = None
    y_high_mm: float | None = None

    def __post_init__(self) -> None:
        # None is "as on x": stored as the value, so that Grid(s, a, b) == Grid(s, a, b, a, b)
        object.__setattr__(self, "y_low_mm", self.low_mm if self.y_low_mm is None else self.y_low_mm)
        object.__setattr__(self, "y_high_mm", self.high_mm if self.y_high_mm is None else self.y_high_mm)
        (x_low, x_high), (y_low, y_high) = self.x_extent_mm, self.y_extent_mm
        values = (self.spacing_mm, x_low, x_high, y_low, y_high)
        if (
            not all(math.isfinite(v) for v in values)
            or self.spacing_mm <= 0
            or x_high < x_low
            or y_high < y_low
        ):
            raise ValueError(
                f"grid spacing {self.spacing_mm} mm over x {x_low}..{x_high} mm, y {y_low}..{y_high} mm "
                "is invalid; give a spacing > 0 and extents with low <= high"
            )

    @classmethod
    def from_json(cls, grid: dict) -> Grid:
        """The grid of a store's ``grid`` metadata; one without ``y_extent_mm`` (every store
        written before grids had their own y extent) is square."""
        return cls(grid["spacing_mm"], *grid["extent_mm"], *grid.get("y_extent_mm", grid["extent_mm"]))

    @property
    def x_extent_mm(self) -> tuple[float, float]:
        return self.low_mm, self.high_mm

    @property
    def y_extent_mm(self) -> tuple[float, float]:
        assert self.y_low_mm is not None and self.y_high_mm is not None  # set in __post_init__
        return self.y_low_mm, self.y_high_mm

    @property
    def x_axis_mm(self) -> np.ndarray:
        """Grid coordinates along x, in mm; the last one is <= ``high_mm``."""
        return self._axis(*self.x_extent_mm)

    @property
    def y_axis_mm(self) -> np.ndarray:
        """Grid coordinates along y, in mm; the last one is <= ``y_high_mm``."""
        return self._axis(*self.y_extent_mm)

    def _axis(self, low: float, high: float) -> np.ndarray:
        count = math.floor((high - low) / self.spacing_mm + 1e-9) + 1
        return low + self.spacing_mm * np.arange(count, dtype=np.float64)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return len(self.y_axis_mm), len(self.x_axis_mm)

    def __len__(self) -> int:
        ny, nx = self.shape
        return ny * nx

    def positions_mm(self) -> np.ndarray:
        """(N, 2) float64 positions in store order (y-major)."""
        y, x = np.meshgrid(self.y_axis_mm, self.x_axis_mm, indexing="ij")
        return np.stack([x.ravel(), y.ravel()], axis=1)

    def to_json(self) -> dict:
        return {
            "spacing_mm": self.spacing_mm,
            "extent_mm": list(self.x_extent_mm),  # x; earlier readers take it for y too
            "y_extent_mm": list(self.y_extent_mm),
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
