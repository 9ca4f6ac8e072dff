"""Latent codes of a move's samples: encoded as they arrive, or looked up on a replay.

With a frozen CAE (the paper) on a recorded grid, every image is encoded once at the start
and each sample's code is read by its ``grid_index``; live samples, and every sample of a
run whose CAE trains online, are encoded as they arrive.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from agent.learner.simulator import Samples, Simulator
from agent.networks.cae import CAE


@runtime_checkable
class RecordedGrid(Protocol):
    """A simulator that answers from recorded images; its samples carry ``grid_index``."""

    def recorded_gray(self) -> np.ndarray:
        """(N, H, W) uint8: every recorded image, in ``grid_index`` order."""
        ...


class SampleCodes:
    """``codes(samples)`` -> (N, 32) float32 codes of a move's samples."""

    def __init__(self, sim: Simulator, cae: CAE, frozen: bool = True) -> None:
        self.cae = cae
        self.table = cae.encode(sim.recorded_gray()) if frozen and isinstance(sim, RecordedGrid) else None

    def __call__(self, samples: Samples) -> np.ndarray:
        if self.table is not None and samples.grid_index is not None:
            return self.table[samples.grid_index]
        return self.cae.encode(samples.gray)
