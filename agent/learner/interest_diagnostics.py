"""How well a run's interest signal stood above its noise, per class of goal.

From a run's per-iteration columns (``it_goal``, ``it_lp``, ``it_lp_change``,
``it_goal_random``, ``it_goal_fallback``) and each goal's class (agent.learner.goals):

- ``choice_share``: the share of goal choices that fell on the class's goals;
- ``lp_positive``: P(LP > 0), over every iteration and every interest entry of its goals;
- ``mean_lp``: the mean LP over the same;
- ``change_mean`` and ``change_snr``: the mean of the rule's signed change at the attempts
  on its goals (agent.learner.lp_rules: positive when a goal got easier) and that mean over
  its standard error (None below 2 attempts or with no spread);

and, for the run, ``uniform_fallback_share`` (choices drawn uniformly because no LP could
choose) and ``random_choice_share`` (every uniform draw: exploration, baseline, oracle or
fallback).
"""

from __future__ import annotations

import numpy as np

from agent.learner.goals import GOAL_CLASS_NAMES


def _snr(changes: np.ndarray) -> tuple[float | None, float | None]:
    """(mean, mean / standard error) of the finite ``changes``."""
    changes = changes[np.isfinite(changes)]
    if len(changes) == 0:
        return None, None
    mean = float(changes.mean())
    if len(changes) < 2 or changes.std(ddof=1) == 0:
        return mean, None
    return mean, mean / float(changes.std(ddof=1) / np.sqrt(len(changes)))


def interest_diagnostics(arrays: dict[str, np.ndarray], goal_class: np.ndarray) -> dict:
    """The diagnostics of the module's docstring; ``goal_class`` (G,) per goal of the bed,
    ``arrays["it_lp"]`` (I, G * modalities), each goal's modalities side by side."""
    goals, lp, changes = arrays["it_goal"], arrays["it_lp"], arrays["it_lp_change"]
    modalities = lp.shape[1] // len(goal_class) if lp.size else 1
    entry_class = np.repeat(goal_class, modalities)
    by_class = {}
    for kind in np.unique(goal_class):
        chosen = goal_class[goals] == kind
        entries = lp[:, entry_class == kind]
        change_mean, change_snr = _snr(changes[chosen])
        by_class[GOAL_CLASS_NAMES[int(kind)]] = {
            "goals": int(np.sum(goal_class == kind)),
            "choice_share": float(chosen.mean()) if len(goals) else None,
            "lp_positive": float(np.mean(entries > 0)) if entries.size else None,
            "mean_lp": float(entries.mean()) if entries.size else None,
            "change_mean": change_mean,
            "change_snr": change_snr,
        }
    return {
        "by_class": by_class,
        "uniform_fallback_share": float(np.mean(arrays["it_goal_fallback"])) if len(goals) else None,
        "random_choice_share": float(np.mean(arrays["it_goal_random"])) if len(goals) else None,
    }
