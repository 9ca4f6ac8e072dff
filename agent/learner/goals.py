"""Goal sets: which images the agent tries to reach.

Every strategy returns indices into the image set, so each goal has an image, a code and a
ground-truth position. ``kmeans`` and ``som`` cluster the latent codes and take, for each
centroid or map node, the image whose code is nearest to it.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2

GOAL_STRATEGIES = ("dataset", "kmeans", "som")


def choose_goals(codes: np.ndarray, count: int, strategy: str, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``count`` goal images among ``codes`` (N, 32)."""
    if count > len(codes):
        raise ValueError(f"goals.count = {count} exceeds the {len(codes)} images available")
    if strategy == "dataset":
        return np.sort(rng.choice(len(codes), count, replace=False))
    if strategy == "kmeans":
        centres, _ = kmeans2(codes.astype(np.float64), count, minit="++", seed=rng)
    elif strategy == "som":
        centres = som(codes, count, rng)
    else:
        raise ValueError(f"goals.strategy = {strategy!r}; choose one of {', '.join(GOAL_STRATEGIES)}")
    return nearest_distinct(codes, centres)


def nearest_distinct(codes: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """For each centre, the nearest code not already taken by an earlier centre."""
    distances = np.linalg.norm(codes[None] - centres[:, None], axis=-1)
    chosen: list[int] = []
    for row in distances:
        row = row.copy()
        row[chosen] = np.inf
        chosen.append(int(np.argmin(row)))
    return np.array(chosen)


def som(codes: np.ndarray, count: int, rng: np.random.Generator, steps: int = 2000) -> np.ndarray:
    """Node weights of a square self-organising map of ``count`` nodes (count must be a square)."""
    side = round(np.sqrt(count))
    if side * side != count:
        raise ValueError(f"goals.count = {count}; the som strategy needs a square number (e.g. 9 for 3x3)")
    grid = np.array([(i, j) for i in range(side) for j in range(side)], np.float64)
    weights = codes[rng.choice(len(codes), count, replace=len(codes) < count)].astype(np.float64)
    for step in range(steps):
        fraction = step / steps
        rate, radius = 0.5 * (1 - fraction) + 0.01, max(side / 2 * (1 - fraction), 0.5)
        sample = codes[rng.integers(len(codes))]
        winner = np.argmin(np.linalg.norm(weights - sample, axis=1))
        influence = np.exp(-np.sum((grid - grid[winner]) ** 2, axis=1) / (2 * radius**2))
        weights += rate * influence[:, None] * (sample - weights)
    return weights
