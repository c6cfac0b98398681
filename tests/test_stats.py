"""taskexp.stats against closed forms, hand-computed cases and SciPy used directly."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from taskexp import stats


@pytest.mark.parametrize("count", [2, 5, 100])
def test_mean_and_ci95_matches_student_t(count):
    values = np.random.default_rng(count).normal(3.0, 2.0, size=count)
    mean, half = stats.mean_and_ci95(values)
    low, high = scipy.stats.t.interval(0.95, count - 1, loc=values.mean(), scale=scipy.stats.sem(values))
    assert mean == pytest.approx(values.mean())
    assert half == pytest.approx((high - low) / 2, rel=1e-10)


def test_mean_and_ci95_of_a_single_value_has_no_interval():
    mean, half = stats.mean_and_ci95(np.array([1.5]))
    assert mean == 1.5 and math.isnan(half)


def test_sd_from_ci95_inverts_the_t_interval():
    values = np.random.default_rng(1).normal(10.0, 4.0, size=25)
    _, half = stats.mean_and_ci95(values)
    assert stats.sd_from_ci95(half, 25) == pytest.approx(values.std(ddof=1), rel=1e-12)
    # The thesis' Table A.1, Std 1.0 / NSR 0 %: 82.8 ± 10.4 over 25 trials → s = 10.4·5 / t(0.975, 24).
    assert stats.sd_from_ci95(10.4, 25) == pytest.approx(10.4 * 5 / 2.0638985616280205, rel=1e-12)


@pytest.mark.parametrize("alternative", ["two-sided", "less", "greater"])
def test_welch_from_stats_matches_scipy_on_raw_samples(alternative):
    rng = np.random.default_rng(2)
    a, b = rng.normal(0.0, 1.0, 10), rng.normal(0.7, 3.0, 25)
    ours = stats.welch(a, b, alternative)
    reference = scipy.stats.ttest_ind(a, b, equal_var=False, alternative=alternative)
    assert ours.statistic == pytest.approx(reference.statistic, rel=1e-12)
    assert ours.p_value == pytest.approx(reference.pvalue, rel=1e-10)


def test_welch_by_hand():
    """t = (x̄a − x̄b)/√(sa²/na + sb²/nb); ν = (sa²/na + sb²/nb)² / ((sa²/na)²/(na−1) + (sb²/nb)²/(nb−1))."""
    va, vb = 4.0 / 10, 9.0 / 25
    t = (1.0 - 0.0) / math.sqrt(va + vb)
    nu = (va + vb) ** 2 / (va**2 / 9 + vb**2 / 24)
    result = stats.welch_from_stats(1.0, 2.0, 10, 0.0, 3.0, 25)
    assert result.statistic == pytest.approx(t, rel=1e-12)
    assert result.p_value == pytest.approx(2 * scipy.stats.t.sf(t, nu), rel=1e-10)


def test_welch_without_spread_is_decided_exactly():
    assert stats.welch_from_stats(1.0, 0.0, 10, 1.0, 0.0, 25).p_value == 1.0
    assert stats.welch_from_stats(1.0, 0.0, 10, 2.0, 0.0, 25).p_value == 0.0
    assert stats.welch_from_stats(1.0, 0.0, 10, 2.0, 0.0, 25, "less").p_value == 0.0
    assert stats.welch_from_stats(1.0, 0.0, 10, 2.0, 0.0, 25, "greater").p_value == 1.0


def test_boschloo_matches_scipy_and_is_at_least_as_powerful_as_fisher():
    for k_a, n_a, k_b in [(7, 10, 16), (10, 10, 16), (2, 10, 20), (5, 5, 25)]:
        result = stats.boschloo(k_a, n_a, k_b, 25)
        table = [[k_a, k_b], [n_a - k_a, 25 - k_b]]  # columns are the two groups
        assert result.p_value == pytest.approx(scipy.stats.boschloo_exact(table).pvalue, rel=1e-9)
        assert result.p_value <= scipy.stats.fisher_exact(table).pvalue + 1e-9
    # Ours 5 of 10 against the thesis' 25 of 25: clearly different; one-sided in the right direction only.
    assert stats.boschloo(5, 10, 25, 25).p_value < 0.001
    assert stats.boschloo(5, 10, 25, 25, "less").p_value < 0.001
    assert stats.boschloo(5, 10, 25, 25, "greater").p_value > 0.5


def test_boschloo_of_identical_extreme_rates_is_one():
    assert stats.boschloo(10, 10, 25, 25).p_value == 1.0  # all successes on both sides
    assert stats.boschloo(0, 10, 0, 25).p_value == 1.0


def test_interquartile_mean_by_hand():
    # n = 8: two values cut at each end, mean of the middle four.
    assert stats.interquartile_mean(np.array([100.0, 1, 2, 3, 4, 5, 6, -50])) == pytest.approx((2 + 3 + 4 + 5) / 4)
    # n = 10: ⌊2.5⌋ = 2 cut at each end (as scipy.stats.trim_mean and rliable).
    assert stats.interquartile_mean(np.arange(10.0)) == pytest.approx(np.mean(np.arange(2, 8)))


def test_iqm_interval_is_scipys_stratified_percentile_bootstrap():
    rng = np.random.default_rng(3)
    tasks = [rng.normal(50, 10, 10), rng.normal(80, 5, 7)]
    iqm, low, high = stats.iqm_with_ci(tasks)
    assert iqm == pytest.approx(scipy.stats.trim_mean(np.concatenate(tasks), 0.25))

    def pooled(*xs, axis):
        return scipy.stats.trim_mean(np.concatenate(xs, axis=axis), 0.25, axis=axis)

    reference = scipy.stats.bootstrap(tuple(tasks), pooled, n_resamples=stats.BOOTSTRAP_RESAMPLES, paired=False,
                                      method="percentile", rng=np.random.default_rng(stats.BOOTSTRAP_SEED))
    assert (low, high) == pytest.approx((reference.confidence_interval.low, reference.confidence_interval.high))
    assert low < iqm < high


def test_stratified_bootstrap_keeps_strata_apart():
    """Two strata of constant scores: every resample has the same pooled IQM, so the interval is a point;
    an unstratified bootstrap of the pooled runs would spread."""
    tasks = [np.zeros(4), np.full(4, 10.0)]
    iqm, low, high = stats.iqm_with_ci(tasks)
    assert iqm == low == high == pytest.approx(5.0)


def test_probability_of_improvement_by_hand():
    x, y = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0])
    # pairs: (1,2)×2 → 0, (2,2)×2 → ½ each, (3,2)×2 → 1: (0 + 1 + 2) / 6 = 0.5
    probability, low, high = stats.probability_of_improvement([x], [y])
    assert probability == pytest.approx(0.5)
    assert probability == pytest.approx(scipy.stats.mannwhitneyu(x, y).statistic / 6)
    assert 0 <= low <= probability <= high <= 1
    # Two tasks: the mean of the per-task probabilities.
    far = stats.probability_of_improvement([x, np.array([5.0, 6.0])], [y, np.array([0.0, 1.0])])[0]
    assert far == pytest.approx((0.5 + 1.0) / 2)


def test_probability_of_improvement_of_separated_samples_is_certain():
    probability, low, high = stats.probability_of_improvement([np.arange(10.0) + 100], [np.arange(10.0)])
    assert probability == low == high == 1.0


def test_performance_profile_by_hand_and_bands():
    tasks = [np.array([1.0, 2.0, 3.0, 4.0]), np.array([10.0, 10.0])]
    thresholds = np.array([0.0, 2.5, 5.0])
    profile, low, high = stats.performance_profile(tasks, thresholds)
    # fraction above τ per task, averaged: τ=0 → (1 + 1)/2, τ=2.5 → (0.5 + 1)/2, τ=5 → (0 + 1)/2
    np.testing.assert_allclose(profile, [1.0, 0.75, 0.5])
    assert low.shape == high.shape == (3,)
    assert np.all(low <= profile + 1e-12) and np.all(profile <= high + 1e-12)
    assert low[0] == high[0] == 1.0  # every resample is above τ = 0


# --- differences with 95 % intervals ---------------------------------------------------------------


@pytest.mark.parametrize("sizes", [(4, 5), (5, 25), (25, 25)])
def test_welch_difference_ci95_is_scipys_welch_interval(sizes):
    rng = np.random.default_rng(sum(sizes))
    a, b = rng.normal(1.0, 0.5, sizes[0]), rng.normal(1.4, 2.0, sizes[1])
    difference = stats.welch_difference_ci95(a, b)
    reference = scipy.stats.ttest_ind(b, a, equal_var=False).confidence_interval(0.95)
    assert difference.estimate == pytest.approx(b.mean() - a.mean())
    assert (difference.low, difference.high) == pytest.approx((reference.low, reference.high), rel=1e-12)


def test_welch_difference_ci95_without_spread_has_zero_width():
    difference = stats.welch_difference_ci95(np.full(5, 2.0), np.full(6, 3.0))
    assert (difference.estimate, difference.low, difference.high) == (1.0, 1.0, 1.0)


@pytest.mark.parametrize(("successes", "n"), [(0, 5), (3, 5), (5, 5), (81, 263)])
def test_wilson_ci95_is_scipys_wilson_interval(successes, n):
    reference = scipy.stats.binomtest(successes, n).proportion_ci(0.95, method="wilson")
    assert stats.wilson_ci95(successes, n) == pytest.approx((reference.low, reference.high), rel=1e-12)


def test_newcombe_difference_ci95_reproduces_newcombe_1998():
    """Newcombe (1998), Statistics in Medicine 17:873–890, Table II, example (a): 56/70 − 48/80,
    method 10 (hybrid score, no continuity correction): 0.0524 to 0.3339."""
    difference = stats.newcombe_difference_ci95(48, 80, 56, 70)
    assert difference.estimate == pytest.approx(0.2)
    assert (round(difference.low, 4), round(difference.high, 4)) == (0.0524, 0.3339)


@pytest.mark.parametrize(("a", "b"), [((5, 5), (5, 5)), ((0, 5), (5, 5)), ((3, 5), (21, 25)), ((0, 25), (0, 5))])
def test_newcombe_difference_ci95_stays_in_range_and_covers_the_estimate(a, b):
    difference = stats.newcombe_difference_ci95(*a, *b)
    assert -1 <= difference.low <= difference.estimate <= difference.high <= 1
    assert difference.high - difference.low > 0  # even at 0 % or 100 % on both sides
