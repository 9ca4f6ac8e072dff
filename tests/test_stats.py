"""The report's statistics against textbook and hand-computed values.

Student's sleep data (Cushny & Peebles, in R's ``datasets::sleep``): extra hours of sleep of
ten patients under two drugs. R gives, for ``t.test(extra ~ group, data = sleep, paired =
TRUE)``: t = -4.0621, df = 9, p = 0.002833, 95 % CI of the mean difference [-2.4598858,
-0.7001142]; unpaired (Welch): t = -1.8608, df = 17.776, p = 0.07939, CI [-3.3654832,
0.2054832].
"""

from __future__ import annotations

import numpy as np
import pytest

from agent.results.stats import (
    bca_interval,
    benjamini_hochberg,
    benjamini_hochberg_by_family,
    mean_interval,
    paired_p,
    paired_power,
    planning_alpha,
    seeds_for_power,
    t_interval,
    tost_p,
    welch_interval,
    welch_p,
)

DRUG_1 = np.array([0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0])
DRUG_2 = np.array([1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4])


def test_paired_t_test_and_interval_match_r_on_the_sleep_data():
    assert paired_p(DRUG_1, DRUG_2) == pytest.approx(0.002833, abs=5e-7)
    assert t_interval(DRUG_1 - DRUG_2) == pytest.approx((-2.4598858, -0.7001142), abs=1e-7)


def test_welch_test_and_interval_match_r_on_the_sleep_data_taken_as_unpaired():
    from scipy import stats

    assert welch_p(DRUG_1, DRUG_2) == pytest.approx(0.07939, abs=5e-6)
    # 9 values a group: below the bootstrap's threshold the interval is Welch's t interval,
    # difference +- t(0.975, Welch-Satterthwaite df) * sqrt(va / n + vb / n)
    a, b = DRUG_1[:9], DRUG_2[:9]
    va, vb = a.var(ddof=1) / 9, b.var(ddof=1) / 9
    df = (va + vb) ** 2 / (va**2 / 8 + vb**2 / 8)
    half = stats.t.ppf(0.975, df) * np.sqrt(va + vb)
    assert welch_interval(a, b) == pytest.approx((a.mean() - b.mean() - half, a.mean() - b.mean() + half))
    assert welch_interval(DRUG_1, DRUG_2) == bca_interval(DRUG_1, DRUG_2)  # from 10 a group


def test_pairing_is_what_makes_the_sleep_data_significant():
    assert paired_p(DRUG_1, DRUG_2) < 0.01 < 0.05 < welch_p(DRUG_1, DRUG_2)


def test_t_interval_below_ten_values_and_bca_from_ten():
    nine = (DRUG_2 - DRUG_1)[:9]
    assert mean_interval(nine) == t_interval(nine)
    ten = DRUG_2 - DRUG_1
    assert mean_interval(ten) == bca_interval(ten) != t_interval(ten)


def test_bca_is_seeded_and_follows_the_skew():
    rng = np.random.default_rng(3)
    skewed = rng.exponential(1.0, 30)
    assert bca_interval(skewed) == bca_interval(skewed)  # the same numbers every time
    assert bca_interval(skewed, seed=1) != bca_interval(skewed)
    low, high = bca_interval(skewed)
    mean = skewed.mean()
    assert low < mean < high and high - mean > mean - low  # a right skew stretches the upper side


def test_tost_is_half_at_the_mean_and_alpha_at_the_90_percent_bound():
    difference = DRUG_2 - DRUG_1
    # mean 1.58, se = 1.58 / 4.062128; the 90 % t interval's upper end: 1.58 + 1.833113 se
    upper_90 = 1.58 + 1.833113 * 1.58 / 4.062128
    assert tost_p(DRUG_2, DRUG_1, upper_90, paired=True) == pytest.approx(0.05, abs=1e-6)
    assert tost_p(DRUG_2, DRUG_1, 1.58, paired=True) == pytest.approx(0.5, abs=1e-9)
    assert tost_p(DRUG_2, DRUG_1, 10.0, paired=True) < 1e-6  # far inside a wide margin
    # the same margins unpaired: Welch's standard error is larger, so equivalence is weaker
    assert tost_p(DRUG_2, DRUG_1, upper_90, paired=False) > 0.05
    assert tost_p(difference, np.zeros(10), 1.58, paired=True) == pytest.approx(0.5, abs=1e-9)
    same = np.array([1.0, 2.0, 3.0])
    assert tost_p(same, same, 0.1, paired=True) == 0.0 and tost_p(same + 1, same, 0.1, paired=True) == 1.0
    with pytest.raises(ValueError, match="margin must be > 0"):
        tost_p(DRUG_2, DRUG_1, 0.0, paired=True)


def test_benjamini_hochberg_by_hand_and_per_family():
    # sorted 0.005, 0.01, 0.03, 0.04 of m = 4: 0.005*4/1 = 0.02, 0.01*4/2 = 0.02, 0.03*4/3 = 0.04, 0.04
    assert benjamini_hochberg([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.02, 0.04, 0.04, 0.02])
    q = benjamini_hochberg_by_family(
        [0.01, 0.04, 0.03, 0.005, 0.02, None, 0.04], ["a", "a", "a", "a", "b", "b", "b"]
    )
    # family b: 0.02 and 0.04 of m = 2 (None is no test): 0.02*2/1 = 0.04, 0.04*2/2 = 0.04
    assert q == pytest.approx([0.02, 0.04, 0.04, 0.02, 0.04, None, 0.04])


@pytest.mark.parametrize(
    "effect, seeds",
    [(0.5, 34), (0.8, 15), (1.0, 10), (0.2, 199)],  # G*Power / Cohen's tables, paired t, 80 %
)
def test_seed_counts_match_the_power_tables(effect, seeds):
    plan = seeds_for_power(sd_difference=2.0, effect=2.0 * effect, alpha=0.05)
    assert plan.seeds == seeds
    assert (
        paired_power(seeds, 2.0 * effect, 2.0, 0.05) >= 0.8 > paired_power(seeds - 1, 2.0 * effect, 2.0, 0.05)
    )


def test_a_family_of_tests_is_planned_at_the_bonferroni_level():
    assert planning_alpha(0.05, 10) == pytest.approx(0.005)
    one, ten = seeds_for_power(1.0, 1.0, 0.05), seeds_for_power(1.0, 1.0, planning_alpha(0.05, 10))
    assert ten.seeds > one.seeds and ten.alpha == pytest.approx(0.005)
    assert seeds_for_power(0.0, 1.0, 0.05).seeds is None  # no spread measured: no plan


@pytest.mark.parametrize("seeds, effect", [(4, 0.10), (5, 0.10), (3, 0.15), (6, 0.15)])
def test_power_at_a_strict_level_and_a_large_effect_matches_simulated_t_tests(seeds, effect):
    """scipy's noncentral t gives NaN in this corner (df 2-5, noncentrality 10-20): the power
    must still be a number, the one simulated paired t-tests give."""
    from scipy import stats

    sd, alpha = 0.019, 0.05 / 168
    differences = np.random.default_rng(seeds).normal(effect, sd, (400_000, seeds))
    t = differences.mean(axis=1) / (differences.std(axis=1, ddof=1) / np.sqrt(seeds))
    simulated = np.mean(np.abs(t) > stats.t.ppf(1 - alpha / 2, seeds - 1))
    assert paired_power(seeds, effect, sd, alpha) == pytest.approx(simulated, abs=0.005)


def test_more_seeds_are_needed_for_a_smaller_effect_never_fewer():
    alpha = 0.05 / 168
    for sd in (0.019, 0.034, 0.048, 0.082):
        plans = [seeds_for_power(sd, effect, alpha).seeds for effect in (0.05, 0.10, 0.15)]
        assert plans == sorted(plans, reverse=True), (sd, plans)
        assert paired_power(plans[0], 0.05, sd, alpha) >= 0.8 > paired_power(plans[0] - 1, 0.05, sd, alpha)
