"""Goal choice rules (``interest.choice``): how ``lp`` mode picks a goal from the LPs.

Each takes the LPs (at least one > 0, except for ``softmax``), the interest generator and
``interest.temperature``:

``argmax``
    the goal of highest LP (the paper);
``proportional``
    a draw with probability ``LP_g / sum(LP)`` (IAC, explauto's discretized progress);
``softmax``
    a draw with probability ``exp(LP_g / temperature) / sum``: low temperatures approach
    ``argmax``, high ones a uniform draw.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def _argmax(lp: np.ndarray, rng: np.random.Generator, temperature: float) -> int:
    return int(np.argmax(lp))


def _proportional(lp: np.ndarray, rng: np.random.Generator, temperature: float) -> int:
    return int(rng.choice(len(lp), p=lp / lp.sum()))


def _softmax(lp: np.ndarray, rng: np.random.Generator, temperature: float) -> int:
    weights = np.exp((lp - lp.max()) / temperature)
    return int(rng.choice(len(lp), p=weights / weights.sum()))


GOAL_CHOICES: dict[str, Callable[[np.ndarray, np.random.Generator, float], int]] = {
    "argmax": _argmax,
    "proportional": _proportional,
    "softmax": _softmax,
}
"""``interest.choice``: the rules by name (see the module's docstring)."""
