"""The codes of an image set in each modality, and what setup.npz adds for modalities."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agent.learner.camera_images import modality_images
from agent.learner.config import ModalityConfig
from agent.networks.cae import CAE
from agent.runs.data import ImageSet


def modality_codes(names: Sequence[str], caes: Sequence[CAE], images: ImageSet) -> list[np.ndarray]:
    """Each modality's (N, 32) codes of ``images``, by its CAE."""
    channels = images.channels()
    return [cae.encode(modality_images(channels, name)) for cae, name in zip(caes, names, strict=True)]


def modality_setup(
    config: ModalityConfig,
    images: ImageSet,
    per_modality: Sequence[np.ndarray],
    test_per_modality: Sequence[np.ndarray],
    goals: np.ndarray,
) -> dict[str, np.ndarray]:
    """setup.npz's arrays of a run with ``modality.use`` other than gray: ``modality_names``
    (M,), and per modality ``goal_code_<name>`` (G, 32) (the codes of ``goals`` among
    ``per_modality``, the image set's) and ``test_code_<name>`` (T, 32); with depth,
    ``goal_depth`` (G, 64, 64), the goals' depth images as the CAE sees them. (``goal_code``
    and ``test_code`` are the first modality's.)"""
    if config.names == ("gray",):
        return {}
    saved = {"modality_names": np.array(config.names)}
    for name, codes, test_codes in zip(config.names, per_modality, test_per_modality, strict=True):
        saved |= {f"goal_code_{name}": codes[goals], f"test_code_{name}": test_codes}
    if "depth" in config.names:
        saved["goal_depth"] = modality_images(images.channels(), "depth")[goals]
    return saved
