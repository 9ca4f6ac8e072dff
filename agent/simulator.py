"""What the agent needs from a simulator: the gantry interface, without mujoco.

``lettuce_mj.gantry.Gantry`` (live rendering) and the recorded-grid replay both satisfy
it; so could a driver for the real robot.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Samples(Protocol):
    """Camera samples of one move, in path order."""

    positions_mm: np.ndarray  # (N, 2) float64, Grbl-style WPos in mm
    gray: np.ndarray  # (N, H, W) uint8
    grid_index: np.ndarray | None  # (N,) recorded-image index on a replay, else None

    def __len__(self) -> int: ...


class Simulator(Protocol):
    """A camera gantry over a bed: workspace [0, 750] mm on x and y."""

    def position(self) -> np.ndarray:
        """Current (x, y) in mm."""
        ...

    def move_to(self, *target: float, clip: bool = False) -> Samples:
        """Move to (x, y) mm; return every camera sample along the move."""
        ...

    def render_at(self, *target: float, clip: bool = False) -> Samples:
        """Jump to (x, y) mm without dynamics and return one sample there."""
        ...

    def sampling_report(self) -> dict[str, float | int]:
        """Numbers about the samples given so far, for the run's summary (may be empty)."""
        ...

    def close(self) -> None: ...
