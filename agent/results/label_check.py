"""Labels by outcome: whether the goals a world calls not learnable are so in what an arm
could reach.

A goal's class (setup.npz ``goal_class``) says why it should not be learnable (its view meets
a distractor, it is imaged on another bed). The check reads the runs of an arm that does
not choose goals by learning progress (``oracle``, else ``babbling``, whose goal errors owe
nothing to which goals it practised) and, per seed, compares each such goal's final error
(agent.results.run_metrics.final_goal_errors_mm) with the median of the learnable goals': the
label holds where every one of them is missed by at least :data:`RATIO` times as much, and
there is at least one (k > 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agent.learner.goals import GOAL_LEARNABLE
from agent.results.run_metrics import Record, final_goal_errors_mm, goal_classes

RATIO = 5.0
OUTCOME_MODES = ("oracle", "babbling")  # in order of preference


def outcome_mode(modes: Sequence[str]) -> str | None:
    """The arm mode whose runs decide the labels, among the modes a condition has."""
    return next((mode for mode in OUTCOME_MODES if mode in modes), None)


def label_rows(seeds: Sequence[int], records: Sequence[Record]) -> list[dict]:
    """One row per seed: k, the learnable goals' median final error, the smallest and the
    median final error of the goals labelled not learnable, the smallest ratio, and whether
    the labels hold."""
    rows = []
    for seed, record in zip(seeds, records, strict=True):
        errors, classes = final_goal_errors_mm(record), goal_classes(record)
        learnable = errors[classes == GOAL_LEARNABLE]
        others = errors[classes != GOAL_LEARNABLE]
        median = float(np.median(learnable)) if len(learnable) else None
        smallest = float(others.min()) if len(others) else None
        ratio = smallest / median if smallest is not None and median else None
        rows.append(
            {
                "seed": seed,
                "k": len(others),
                "learnable_median_mm": median,
                "labelled_min_mm": smallest,
                "labelled_median_mm": float(np.median(others)) if len(others) else None,
                "min_ratio": ratio,
                "holds": ratio is not None and ratio >= RATIO,
            }
        )
    return rows
