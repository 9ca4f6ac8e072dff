"""Goal sets: which images the agent tries to reach.

Every strategy returns indices into the image set, so each goal has an image, a code and a
ground-truth position. ``kmeans`` and ``som`` cluster the latent codes and take, for each
centroid or map node, the image whose code is nearest to it.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2

from agent.learner.som import train_offline

# som-online starts from dataset goals, which the run then moves (agent.learner.moving_goals.OnlineGoals).
GOAL_STRATEGIES = ("dataset", "kmeans", "som", "som-online")
GOAL_SCHEDULES = ("free", "blocked", "blocked-region")  # agent.learner.schedule

# setup.npz ``goal_class``: what kind of goal each is (worlds with distractors add their own).
GOAL_LEARNABLE = 0
GOAL_DISTRACTED = 1  # its view lies wholly in a noise screen (or, goals_inside -1, meets a distractor)
GOAL_UNREACHABLE = 2
GOAL_GROWN = 3  # changed by growth
GOAL_CLASS_NAMES = {
    GOAL_LEARNABLE: "learnable",
    GOAL_DISTRACTED: "distractor",
    GOAL_UNREACHABLE: "unreachable",
    GOAL_GROWN: "grown",
}


def choose_goals(codes: np.ndarray, count: int, strategy: str, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``count`` goal images among ``codes`` (N, 32)."""
    if count > len(codes):
        raise ValueError(f"goals.count = {count} exceeds the {len(codes)} images available")
    if strategy in ("dataset", "som-online"):
        return np.sort(rng.choice(len(codes), count, replace=False))
    if strategy == "kmeans":
        centres, _ = kmeans2(codes.astype(np.float64), count, minit="++", seed=rng)
    elif strategy == "som":
        centres = train_offline(codes, count, rng)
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
