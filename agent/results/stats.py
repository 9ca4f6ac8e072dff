"""The statistics of a sweep's report: bootstrap intervals, Welch tests, Benjamini-Hochberg.

All from scipy.stats; the bootstrap is the percentile one, seeded, so a report redrawn
from the same runs gives the same numbers.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

BOOTSTRAP_RESAMPLES = 10_000
CONFIDENCE = 0.95


def _difference_of_means(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    return a.mean(axis=axis) - b.mean(axis=axis)


def bootstrap_ci(*groups: np.ndarray, seed: int = 0) -> tuple[float, float] | None:
    """95 % percentile-bootstrap interval of the mean of one group, or of mean(a) - mean(b)
    for two (each resampled on its own); None when a group has fewer than 2 values."""
    groups = tuple(np.asarray(g, np.float64) for g in groups)
    if any(len(g) < 2 for g in groups):
        return None
    if np.all([np.ptp(g) == 0 for g in groups]):
        value = float(np.mean(groups[0]) - (np.mean(groups[1]) if len(groups) == 2 else 0.0))
        return value, value
    statistic = np.mean if len(groups) == 1 else _difference_of_means
    result = stats.bootstrap(
        groups,
        statistic,
        n_resamples=BOOTSTRAP_RESAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def welch_p(a: np.ndarray, b: np.ndarray) -> float | None:
    """Two-sided Welch t-test p value; None when undefined (fewer than 2 each, or no variance)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if len(a) < 2 or len(b) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return None
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def benjamini_hochberg(p_values: list[float | None]) -> list[float | None]:
    """Benjamini-Hochberg q values of the defined p values (None stays None), in input order."""
    defined = [i for i, p in enumerate(p_values) if p is not None]
    q: list[float | None] = [None] * len(p_values)
    if defined:
        adjusted = stats.false_discovery_control([p_values[i] for i in defined])
        for index, value in zip(defined, adjusted, strict=True):
            q[index] = float(value)
    return q
