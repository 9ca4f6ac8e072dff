"""Motor values: what the forward and inverse models see of a position (mm).

A position maps linearly onto [0, 1] over the workspace's travel, the same on x and y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Runs written before setup.npz recorded their workspace all had the gantry's 0-750 mm travel.
_WORKSPACE_OF_OLDER_RUNS_MM = (0.0, 750.0)


@dataclass(frozen=True)
class MotorSpace:
    """Positions in mm <-> motor values in [0, 1] over the travel ``low_mm``..``high_mm``."""

    low_mm: float
    high_mm: float

    @property
    def span_mm(self) -> float:
        return self.high_mm - self.low_mm

    def to_motor(self, positions_mm: np.ndarray) -> np.ndarray:
        return (positions_mm - self.low_mm) / self.span_mm

    def to_mm(self, motor: np.ndarray) -> np.ndarray:
        return self.low_mm + motor * self.span_mm

    def reaches(self, positions_mm: np.ndarray) -> np.ndarray:
        """(N,) whether each (x, y) lies inside the travel."""
        positions = np.asarray(positions_mm, np.float64)
        return np.all((positions >= self.low_mm - 1e-9) & (positions <= self.high_mm + 1e-9), axis=1)

    @classmethod
    def of_setup(cls, setup: dict[str, np.ndarray]) -> MotorSpace:
        """The motor space a run's setup.npz records."""
        low, high = setup.get("workspace_mm", _WORKSPACE_OF_OLDER_RUNS_MM)
        return cls(float(low), float(high))
