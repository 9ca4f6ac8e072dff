"""Latent codes of a move's samples in one modality: encoded as they arrive, or looked up on a replay.

With a frozen CAE (the paper) on a recorded grid, every image is encoded once at the start
and each sample's code is read by its ``grid_index``; live samples, and every sample of a
run whose CAE trains online, are encoded as they arrive.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from agent.learner.camera_images import modality_images
from agent.learner.simulator import Samples, Simulator
from agent.networks.cae import CAE, LATENT_SIZE

if TYPE_CHECKING:
    from lettuce_mj.datasets.grid import GridImages


def code_columns(modality: int) -> slice:
    """Modality ``modality``'s columns of codes stacked side by side (agent.learner.modalities)."""
    return slice(modality * LATENT_SIZE, (modality + 1) * LATENT_SIZE)


@runtime_checkable
class RecordedGrid(Protocol):
    """A simulator that answers from recorded images; its samples carry ``grid_index``."""

    @property
    def recorded(self) -> GridImages:
        """Every recorded image by channel, in ``grid_index`` order."""
        ...


class SampleCodes:
    """``codes(samples)`` -> (N, 32) float32 codes of a move's samples in ``modality``."""

    def __init__(self, sim: Simulator, cae: CAE, modality: str = "gray", frozen: bool = True) -> None:
        self.cae, self.modality = cae, modality
        recorded = sim.recorded.images if frozen and isinstance(sim, RecordedGrid) else None
        self.table = cae.encode(modality_images(recorded, modality)) if recorded is not None else None

    def __call__(self, samples: Samples) -> np.ndarray:
        if self.table is not None and samples.grid_index is not None:
            return self.table[samples.grid_index]
        return self.cae.encode(modality_images(samples.images, self.modality))
