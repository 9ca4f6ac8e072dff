"""Test-set error against the trivial baseline: predicting the test set's mean."""

from __future__ import annotations

import numpy as np


def mean_predictor_mse(values: np.ndarray) -> float:
    """Mean squared Euclidean distance of (N, D) ``values`` to their mean (total variance)."""
    return float(((values - values.mean(axis=0)) ** 2).sum(axis=1).mean())


def r_squared(mse: np.ndarray | float, baseline: float) -> np.ndarray | float:
    """1 - MSE / baseline: 0 is the mean predictor, 1 a perfect model, < 0 worse than the mean."""
    return 1.0 - np.asarray(mse) / baseline
