"""What the agent needs from a simulator: the gantry interface, without mujoco.

``lettuce_mj.sim.gantry.Gantry`` (live rendering) and the recorded-grid replay both satisfy
it; so could a driver for the real robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np


class Samples(Protocol):
    """Camera samples of one move, in path order."""

    @property
    def positions_mm(self) -> np.ndarray:
        """(N, 2) float64, Grbl-style WPos in mm."""
        ...

    @property
    def times_s(self) -> np.ndarray:
        """(N,) simulated time of each sample."""
        ...

    @property
    def gray(self) -> np.ndarray:
        """(N, H, W) uint8."""
        ...

    @property
    def images(self) -> Mapping[str, np.ndarray]:
        """Every rendered channel, (N, ...) each."""
        ...

    @property
    def grid_index(self) -> np.ndarray | None:
        """(N,) recorded-image index on a replay, else None."""
        ...

    def __len__(self) -> int: ...


class WorldView(Protocol):
    """How a recording shows the simulated world: the static scene, then the gantry's poses."""

    def log_static(self) -> None: ...

    def send_poses(self, positions_mm: np.ndarray, indexes: list) -> None:
        """Gantry poses at ``positions_mm`` (N, 2) on the given rerun time columns."""
        ...

    def log_sample_images(self, samples: Any, iteration: int) -> None:
        """The images of a move's last sample, at ``iteration``."""
        ...

    def send_samples(self, positions_mm: np.ndarray, iterations: np.ndarray, times_s: np.ndarray) -> None:
        """The poses of camera samples, on the ``iteration`` and ``sim_time`` timelines."""
        ...


class Simulator(Protocol):
    """A camera gantry over a bed, moved in mm within its workspace."""

    workspace_mm: tuple[float, float]
    """Soft limits (low, high) in mm, the same on x and y."""

    @property
    def gray_shape(self) -> tuple[int, int]:
        """(height, width) of the gray images the samples carry."""
        ...

    def position(self) -> np.ndarray:
        """Current (x, y) in mm."""
        ...

    def move_to(self, *target: float, clip: bool = False) -> Samples:
        """Move to (x, y) mm; return every camera sample along the move."""
        ...

    def render_at(self, *target: float, clip: bool = False) -> Samples:
        """Jump to (x, y) mm without dynamics and return one sample there."""
        ...

    def world_scene(self) -> object | None:
        """The simulated world, for a recording to draw (agent.run_logger gives it to
        lettuce_mj.viewing's scene logger); None: a simulator without a 3D world."""
        ...

    def sampling_report(self) -> dict[str, float | int | str | None]:
        """Numbers about the samples given so far, for the run's summary (may be empty)."""
        ...

    def close(self) -> None: ...
