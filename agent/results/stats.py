"""The statistics of a sweep's report: intervals, paired and Welch t-tests, TOST equivalence,
Benjamini-Hochberg per family, and the seed count a planned comparison needs.

All from scipy.stats. Intervals of a mean (or of a paired difference) are Student t intervals
below :data:`BOOTSTRAP_FROM` values and BCa bootstrap intervals from there up (the t interval
leans on normality that a handful of seeds cannot check; the bootstrap needs enough values to
resample). The bootstrap is seeded, so a report redrawn from the same runs gives the same
numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import integrate, stats

BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_FROM = 10
CONFIDENCE = 0.95
POWER = 0.8


def _values(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, np.float64).ravel()


def t_interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float] | None:
    """Student t interval of the mean; None below 2 values."""
    values = _values(values)
    if len(values) < 2:
        return None
    half = stats.t.ppf(0.5 + confidence / 2, len(values) - 1) * stats.sem(values)
    return float(values.mean() - half), float(values.mean() + half)


def bca_interval(*groups: np.ndarray, seed: int = 0) -> tuple[float, float] | None:
    """BCa bootstrap 95 % interval of the mean of one group, or of mean(a) - mean(b) for two
    (each resampled on its own); None when a group has fewer than 2 values."""
    groups = tuple(_values(g) for g in groups)
    if any(len(g) < 2 for g in groups):
        return None
    if all(np.ptp(g) == 0 for g in groups):  # no spread: the bootstrap has nothing to resample
        value = float(groups[0][0] - (groups[1][0] if len(groups) == 2 else 0.0))
        return value, value
    result = stats.bootstrap(
        groups,
        np.mean if len(groups) == 1 else _difference_of_means,
        n_resamples=BOOTSTRAP_RESAMPLES,
        confidence_level=CONFIDENCE,
        method="BCa",
        rng=np.random.default_rng(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def _difference_of_means(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    return a.mean(axis=axis) - b.mean(axis=axis)


def mean_interval(values: np.ndarray) -> tuple[float, float] | None:
    """The 95 % interval of a mean (or of the mean of paired differences): t below
    :data:`BOOTSTRAP_FROM` values, BCa bootstrap from there up."""
    values = _values(values)
    return t_interval(values) if len(values) < BOOTSTRAP_FROM else bca_interval(values)


def interval_method(count: int) -> str:
    """The name of the interval :func:`mean_interval` gives for ``count`` values."""
    return "t" if count < BOOTSTRAP_FROM else "BCa"


def welch_interval(a: np.ndarray, b: np.ndarray) -> tuple[float, float] | None:
    """95 % interval of mean(a) - mean(b) for unpaired groups: Welch's t interval below
    :data:`BOOTSTRAP_FROM` values in either group, the two-sample BCa bootstrap from there up."""
    a, b = _values(a), _values(b)
    if len(a) < 2 or len(b) < 2:
        return None
    if min(len(a), len(b)) >= BOOTSTRAP_FROM:
        return bca_interval(a, b)
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        value = float(a[0] - b[0])
        return value, value
    interval = stats.ttest_ind(a, b, equal_var=False).confidence_interval(CONFIDENCE)
    return float(interval.low), float(interval.high)


def paired_p(a: np.ndarray, b: np.ndarray) -> float | None:
    """Two-sided paired t-test p of a - b (same seeds, same order); None when undefined (fewer
    than 2 pairs, or differences without spread)."""
    differences = _values(a) - _values(b)
    if len(differences) < 2 or np.ptp(differences) == 0:
        return None
    return float(stats.ttest_1samp(differences, 0.0).pvalue)


def welch_p(a: np.ndarray, b: np.ndarray) -> float | None:
    """Two-sided Welch t-test p value; None when undefined (fewer than 2 each, or no variance)."""
    a, b = _values(a), _values(b)
    if len(a) < 2 or len(b) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return None
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def _difference_and_error(a: np.ndarray, b: np.ndarray, paired: bool) -> tuple[float, float, float]:
    """Mean difference, its standard error and the degrees of freedom (Welch-Satterthwaite
    for unpaired groups)."""
    a, b = _values(a), _values(b)
    if paired:
        differences = a - b
        return float(differences.mean()), float(stats.sem(differences)), len(differences) - 1.0
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    return float(a.mean() - b.mean()), float(np.sqrt(va + vb)), float(df)


def tost_p(a: np.ndarray, b: np.ndarray, margin: float, paired: bool) -> float | None:
    """Two one-sided tests of equivalence: p of rejecting |mean difference| >= ``margin``
    (the larger of the two one-sided p values; below alpha, a and b are equivalent within
    the margin at level alpha). Paired on the differences, or Welch's for unpaired groups.
    None below 2 values a group; without spread, 0 inside the margin and 1 outside (the
    t statistics' limits)."""
    if margin <= 0:
        raise ValueError(f"an equivalence margin must be > 0, not {margin}")
    a, b = _values(a), _values(b)
    if min(len(a), len(b)) < 2:
        return None
    difference, error, df = _difference_and_error(a, b, paired)
    if not error > 0:
        return 0.0 if abs(difference) < margin else 1.0
    above_lower = stats.t.sf((difference + margin) / error, df)  # H0: difference <= -margin
    below_upper = stats.t.cdf((difference - margin) / error, df)  # H0: difference >= +margin
    return float(max(above_lower, below_upper))


def benjamini_hochberg(p_values: list[float | None]) -> list[float | None]:
    """Benjamini-Hochberg q values of the defined p values (None stays None), in input order."""
    defined = [i for i, p in enumerate(p_values) if p is not None]
    q: list[float | None] = [None] * len(p_values)
    if defined:
        adjusted = stats.false_discovery_control([p_values[i] for i in defined])
        for index, value in zip(defined, adjusted, strict=True):
            q[index] = float(value)
    return q


def benjamini_hochberg_by_family(p_values: list[float | None], families: list[str]) -> list[float | None]:
    """Benjamini-Hochberg q values computed within each family (one question, one family)."""
    q: list[float | None] = [None] * len(p_values)
    for family in dict.fromkeys(families):
        members = [i for i, name in enumerate(families) if name == family]
        for index, value in zip(members, benjamini_hochberg([p_values[i] for i in members]), strict=True):
            q[index] = value
    return q


def planning_alpha(alpha: float, tests: int) -> float:
    """The per-test level a seed count is planned at for a family of ``tests`` tests under
    Benjamini-Hochberg: the Bonferroni bound alpha / m, which BH never falls below for a
    test that is to be declared on its own, so the plan is conservative."""
    return alpha / max(1, tests)


def paired_power(seeds: int, effect: float, sd_difference: float, alpha: float) -> float:
    """Power of a two-sided paired t-test at level ``alpha`` with ``seeds`` pairs to detect a
    true mean difference ``effect`` when the differences have sd ``sd_difference`` (the
    noncentral t distribution)."""
    df = seeds - 1
    noncentrality = abs(effect) / sd_difference * np.sqrt(seeds)
    critical = stats.t.ppf(1 - alpha / 2, df)
    power = stats.nct.sf(critical, df, noncentrality) + stats.nct.cdf(-critical, df, noncentrality)
    if np.isfinite(power):
        return float(power)

    # scipy's noncentral t gives NaN at few seeds and a large noncentrality: integrate
    # P(|Z + nc| > critical * sqrt(V / df)) over V ~ chi2(df) instead
    def rejected(v: float) -> float:
        bound = critical * np.sqrt(v / df)
        return float(
            (stats.norm.sf(bound - noncentrality) + stats.norm.cdf(-bound - noncentrality))
            * stats.chi2.pdf(v, df)
        )

    return float(integrate.quad(rejected, 0.0, np.inf, limit=200)[0])


@dataclass(frozen=True)
class SeedPlan:
    """How many seeds a paired comparison needs: :func:`seeds_for_power`'s answer."""

    seeds: int | None  # None: not reached within max_seeds, or no spread measured
    alpha: float  # the per-test level planned at
    effect: float
    sd_difference: float


def seeds_for_power(
    sd_difference: float, effect: float, alpha: float, power: float = POWER, max_seeds: int = 10_000
) -> SeedPlan:
    """The smallest number of paired seeds (>= 2) at which a two-sided paired t-test at level
    ``alpha`` reaches ``power`` against a true difference ``effect``, given a pilot's sd of the
    paired differences; ``alpha`` is the per-test level (see :func:`planning_alpha`)."""
    if not (sd_difference > 0 and effect != 0):
        return SeedPlan(None, alpha, effect, sd_difference)
    low, high = 2, 2
    while paired_power(high, effect, sd_difference, alpha) < power:
        if high >= max_seeds:
            return SeedPlan(None, alpha, effect, sd_difference)
        low, high = high, min(2 * high, max_seeds)
    while low < high:  # power grows with the seed count: bisect for the first n that reaches it
        middle = (low + high) // 2
        if paired_power(middle, effect, sd_difference, alpha) >= power:
            high = middle
        else:
            low = middle + 1
    return SeedPlan(high, alpha, effect, sd_difference)
