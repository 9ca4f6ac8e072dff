"""Test-set error against the trivial baseline: predicting the test set's mean."""

from __future__ import annotations

import numpy as np


def mean_predictor_mse(values: np.ndarray) -> float:
    """Mean squared Euclidean distance of (N, D) ``values`` to their mean (total variance)."""
    return float(((values - values.mean(axis=0)) ** 2).sum(axis=1).mean())


def r_squared(mse: np.ndarray | float, baseline: float) -> np.ndarray | float:
    """1 - MSE / baseline: 0 is the mean predictor, 1 a perfect model, < 0 worse than the mean."""
    return 1.0 - np.asarray(mse) / baseline


def sample_spread(positions_mm: np.ndarray, low_mm: float, high_mm: float, cell_mm: float = 50.0) -> float:
    """How evenly the (N, 2) ``positions_mm`` cover the workspace: the entropy of their counts
    over its ``cell_mm`` square cells, divided by its most (every cell equally often): 1 for
    an even cover, 0 for one cell."""
    cells = max(2, int(np.ceil((high_mm - low_mm) / cell_mm)))
    index = np.clip(((np.asarray(positions_mm) - low_mm) // cell_mm).astype(int), 0, cells - 1)
    counts = np.bincount(index[:, 0] * cells + index[:, 1], minlength=cells**2)
    shares = counts[counts > 0] / counts.sum()
    return float(-(shares * np.log(shares)).sum() / np.log(cells**2))
