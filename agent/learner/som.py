"""Self-organising maps over the latent codes: a square grid of nodes whose weights follow the
codes presented to them (Kohonen's rule, Gaussian neighbourhood on the grid).

Used offline to pick goal images (``goals.strategy = "som"``) and online as goals that
organise themselves from what the camera sees (``"som-online"``).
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


class OnlineGoals:
    """Goals that organise themselves during a run: the nodes of a map trained on the codes
    of every camera sample. Its rate and radius fall linearly over the run, from ``rate`` to a
    tenth of it and from ``radius`` to 0.5 grid cells."""

    def __init__(self, initial_codes: np.ndarray, rate: float, radius: float, iterations: int) -> None:
        self.som = SelfOrganisingMap(initial_codes)
        self.rate, self.radius, self.iterations = rate, radius, iterations
        self.evaluated_codes: list[np.ndarray] = []  # the goals at each evaluation
        self.evaluated_predictions: list[np.ndarray] = []  # the inverse model's motor for each

    @property
    def codes(self) -> np.ndarray:
        """The current goals: (G, 32), one per node."""
        return self.som.weights

    def observe(self, codes: np.ndarray, iteration: int) -> None:
        """Train the map on the codes of one iteration's samples."""
        fraction = min(iteration / self.iterations, 1.0)
        rate = self.rate * (1 - 0.9 * fraction)
        radius = max(self.radius * (1 - fraction), 0.5)
        self.som.present(codes, rate, radius)

    def record(self, predicted_motor: np.ndarray) -> None:
        """Keep the goals of an evaluation and where the inverse model puts them."""
        self.evaluated_codes.append(self.codes.copy())
        self.evaluated_predictions.append(np.asarray(predicted_motor, np.float64))

    def arrays(self) -> dict[str, np.ndarray]:
        """``eval_som_code`` (E, G, 32) and ``eval_som_prediction`` (E, G, 2, motor units)."""
        return {
            "eval_som_code": np.array(self.evaluated_codes, np.float64),
            "eval_som_prediction": np.array(self.evaluated_predictions, np.float64),
        }

    def state_dict(self) -> dict:
        return {
            "weights": self.som.weights.copy(),
            "evaluated_codes": list(self.evaluated_codes),
            "evaluated_predictions": list(self.evaluated_predictions),
        }

    def load_state_dict(self, state: dict) -> None:
        self.som.weights[:] = state["weights"]
        self.evaluated_codes = list(state["evaluated_codes"])
        self.evaluated_predictions = list(state["evaluated_predictions"])
