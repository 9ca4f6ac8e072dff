"""Early against late learning (the paper's plasticity against stability): a curve's mean
over the run's first and last :func:`early_late_window` iterations.

The paper compares p_em 0.1 and 0.01 over the first and the last 1000 of its 5000
iterations; a shorter run uses its first and last fifth instead.
"""

from __future__ import annotations

import numpy as np

EARLY_LATE_ITERATIONS = 1000


def early_late_window(iterations: int) -> int:
    """The span compared: :data:`EARLY_LATE_ITERATIONS`, or a fifth of a shorter run (at least 1)."""
    return max(1, min(EARLY_LATE_ITERATIONS, iterations // 5))


def early_late(values: np.ndarray, eval_iteration: np.ndarray, iterations: int) -> dict:
    """``iterations`` (the window), and the mean of ``values`` (E,) over the evaluations after
    iterations 1 .. window (``early``) and after the last window (``late``): an evaluation at
    t follows iterations 0 .. t-1, so the one at 0, before any learning, is in neither. None
    where no evaluation falls in a window."""
    window = early_late_window(iterations)
    spans = {"early": (0, window), "late": (iterations - window, iterations)}
    means: dict = {"iterations": window}
    for name, (after, upto) in spans.items():
        inside = (eval_iteration > after) & (eval_iteration <= upto)
        means[name] = float(np.mean(values[inside])) if inside.any() else None
    return means
