"""The one check every environment's action goes through: its shape and a real dtype."""

from __future__ import annotations

import numpy as np


def checked_action(action: object, shape: tuple[int, ...], meaning: str) -> np.ndarray:
    """``action`` as a float64 array of ``shape``, or a ValueError naming the shape and dtype
    expected and received (``meaning`` says what the values are)."""
    try:
        array = np.asarray(action)
    except ValueError:  # a ragged sequence
        array = np.asarray(action, object)
    if array.shape != shape or array.dtype.kind not in "iuf":
        raise ValueError(
            f"action of shape {array.shape} {array.dtype}: expected shape {shape} of real numbers "
            f"({meaning}), e.g. np.zeros({shape})"
        )
    return array.astype(np.float64)
