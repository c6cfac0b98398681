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


# --- paired samples ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_paired_t_and_its_interval_are_scipys_ttest_rel(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(50, 20, 7)
    b = a + rng.normal(1.0, 3.0, 7)
    expected = scipy.stats.ttest_rel(b, a)
    test, interval = stats.paired_t(b - a), stats.paired_difference_ci95(b - a)
    assert test.statistic == pytest.approx(expected.statistic, rel=1e-12)
    assert test.p_value == pytest.approx(expected.pvalue, rel=1e-10)
    ci = expected.confidence_interval()
    assert (interval.estimate, interval.low, interval.high) == pytest.approx(((b - a).mean(), ci.low, ci.high))


@pytest.mark.parametrize("shift", [-4.0, 0.3, 2.5])
def test_paired_tost_is_two_one_sided_one_sample_t_tests(shift):
    d = np.random.default_rng(1).normal(shift, 2.0, 8)
    bound = 3.0
    same = stats.paired_equivalence(d, bound)
    lower = scipy.stats.ttest_1samp(d, -bound, alternative="greater").pvalue
    upper = scipy.stats.ttest_1samp(d, bound, alternative="less").pvalue
    assert same.p_value == pytest.approx(max(lower, upper), rel=1e-10)
    ci90 = scipy.stats.ttest_1samp(d, 0.0).confidence_interval(0.90)
    assert (same.difference.low, same.difference.high) == pytest.approx((ci90.low, ci90.high))
    assert same.holds == (-bound < ci90.low and ci90.high < bound)  # TOST at 5 % = the 90 % interval inside


def test_paired_tests_without_spread_are_decided_exactly():
    assert stats.paired_t(np.zeros(5)).p_value == 1.0 and stats.paired_t(np.full(5, 0.5)).p_value == 0.0
    assert stats.paired_equivalence(np.zeros(5), 1.0).holds and not stats.paired_equivalence(np.full(5, 2.0), 1.0).holds


@pytest.mark.parametrize(("only_a", "only_b"), [(0, 0), (1, 6), (5, 2), (0, 4)])
def test_mcnemar_exact_is_the_binomial_test_of_the_discordant_pairs(only_a, only_b):
    test = stats.mcnemar_exact(only_a, only_b)
    expected = 1.0 if only_a + only_b == 0 else scipy.stats.binomtest(only_b, only_a + only_b, 0.5).pvalue
    assert test.p_value == pytest.approx(expected)


@pytest.mark.parametrize("table", [(3, 0, 0, 2), (2, 1, 3, 4), (10, 4, 1, 5), (0, 0, 6, 0), (7, 2, 2, 1)])
@pytest.mark.parametrize("delta", [-0.6, -0.2, 0.0, 0.15, 0.5])
def test_tangos_restricted_estimate_maximises_the_likelihood_under_the_null(table, delta):
    """The closed-form q̃ of :func:`tango_score` is the maximum of the multinomial likelihood of the table with
    P(only b) − P(only a) = Δ₀ (found numerically), and T is its score statistic."""
    import scipy.optimize

    both, f, g, neither = table
    n = sum(table)
    concordant = both + neither

    def negative_log_likelihood(q):  # P(only a) = q, P(only b) = q + Δ₀, P(concordant) = 1 − 2q − Δ₀
        probabilities = np.array([q, q + delta, 1 - 2 * q - delta])
        counts = np.array([f, g, concordant])
        return -float(np.sum(counts[counts > 0] * np.log(probabilities[counts > 0])))

    low, high = max(0.0, -delta) + 1e-12, (1 - delta) / 2 - 1e-12
    q = scipy.optimize.minimize_scalar(negative_log_likelihood, bounds=(low, high), method="bounded",
                                       options={"xatol": 1e-12}).x
    variance = n * (2 * q + delta * (1 - delta))
    assert stats.tango_score(*table, delta) == pytest.approx((g - f - n * delta) / math.sqrt(variance), rel=1e-4)


@pytest.mark.parametrize("table", [(3, 0, 0, 2), (2, 1, 3, 4), (10, 4, 1, 5), (0, 5, 0, 0), (20, 0, 0, 0)])
def test_tangos_interval_holds_the_deltas_its_score_test_accepts(table):
    z = scipy.stats.norm.ppf(0.975)
    interval = stats.tango_difference_ci95(*table)
    n = sum(table)
    assert interval.estimate == pytest.approx((table[2] - table[1]) / n)
    assert -1 <= interval.low <= interval.estimate <= interval.high <= 1
    for bound, outside in ((interval.low, interval.low - 1e-6), (interval.high, interval.high + 1e-6)):
        if abs(bound) < 1:
            assert abs(stats.tango_score(*table, bound)) <= z + 1e-9
            assert abs(stats.tango_score(*table, outside)) > z - 1e-6


def test_tangos_interval_stays_wide_without_discordant_pairs():
    """0 of 5 pairs discordant does not show the rates equal: the interval is ± 43 pp (Tango's closed form
    here: Δ₀ with n Δ₀² = z² Δ₀ (1 − Δ₀), i.e. Δ₀ = z² / (n + z²))."""
    z = scipy.stats.norm.ppf(0.975)
    interval = stats.tango_difference_ci95(3, 0, 0, 2)
    assert interval.high == pytest.approx(z**2 / (5 + z**2), abs=1e-9) == pytest.approx(-interval.low, abs=1e-9)
    assert not stats.tango_equivalence(3, 0, 0, 2, 0.10).holds
    assert stats.tango_equivalence(60, 0, 0, 40, 0.10).holds  # 100 concordant pairs: within ± 10 pp


def test_tangos_interval_covers_the_true_difference():
    """95 % coverage (Monte Carlo, 4,000 tables of 20 correlated pairs, fixed seed): at least 93 %."""
    rng = np.random.default_rng(0)
    probabilities = np.array([0.45, 0.10, 0.20, 0.25])  # both, only a, only b, neither: Δ = 0.10
    tables = rng.multinomial(20, probabilities, size=4000)
    covered = [(lambda i: i.low <= 0.10 <= i.high)(stats.tango_difference_ci95(*t)) for t in tables]
    assert np.mean(covered) >= 0.93
