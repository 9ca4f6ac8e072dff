"""Self-organising maps over the latent codes: a square grid of nodes whose weights follow the
codes presented to them (Kohonen's rule, Gaussian neighbourhood on the grid).

Used offline to pick goal images (``goals.strategy = "som"``) and online as goals that
organise themselves from what the camera sees (``"som-online"``, agent.learner.moving_goals).
"""

from __future__ import annotations

import numpy as np


class SelfOrganisingMap:
    """``side`` x ``side`` nodes; node ``k`` sits at grid cell ``divmod(k, side)``."""

    def __init__(self, weights: np.ndarray) -> None:
        count = len(weights)
        side = round(np.sqrt(count))
        if side * side != count:
            raise ValueError(
                f"goals.count = {count}; a self-organising map needs a square number (e.g. 9 for 3x3)"
            )
        self.weights = np.array(weights, np.float64)
        self.grid = np.array([divmod(k, side) for k in range(count)], np.float64)

    @property
    def side(self) -> int:
        return round(np.sqrt(len(self.weights)))

    def winner(self, code: np.ndarray) -> int:
        """The node whose weights are nearest to ``code``."""
        return int(np.argmin(np.linalg.norm(self.weights - code, axis=1)))

    def present(self, codes: np.ndarray, rate: float, radius: float) -> None:
        """Move the nodes toward each code in turn: the winner by ``rate``, the others by
        ``rate`` times a Gaussian of their grid distance to the winner (width ``radius``)."""
        for code in np.asarray(codes, np.float64):
            winner = self.winner(code)
            influence = np.exp(-np.sum((self.grid - self.grid[winner]) ** 2, axis=1) / (2 * radius**2))
            self.weights += rate * influence[:, None] * (code - self.weights)


def train_offline(codes: np.ndarray, count: int, rng: np.random.Generator, steps: int = 2000) -> np.ndarray:
    """Node weights of a map of ``count`` nodes trained on random draws from ``codes`` (N, 32),
    rate 0.51 -> 0.01 and radius side/2 -> 0.5, both linear over ``steps``."""
    som = SelfOrganisingMap(codes[rng.choice(len(codes), count, replace=len(codes) < count)])
    for step in range(steps):
        fraction = step / steps
        rate, radius = 0.5 * (1 - fraction) + 0.01, max(som.side / 2 * (1 - fraction), 0.5)
        som.present(codes[rng.integers(len(codes))][None], rate, radius)
    return som.weights
