"""Statistics shared by the entropy measurement, the reports and the claim checks.

* Student-t intervals of a mean (the thesis' "average and 95 % confidence interval").
* Tests of agreement with a published cell: Welch's t-test from summary statistics, with the
  standard deviation reconstructed from a published mean, 95 % half-width and n, and
  Boschloo's exact unconditional test for two success counts.
* Differences of two samples with 95 % intervals: Welch's for means, Newcombe's hybrid score
  interval for success proportions; and equivalence against a margin (two one-sided tests, TOST,
  on the same two intervals), with the smallest difference the difference test would detect.
* Paired samples (both sides ran the same seeds, i.e. the same trials): the paired t-test, interval and
  TOST of the per-seed differences; McNemar's exact test and Tango's score interval (and its TOST) for success.
* Robust aggregates of Agarwal et al., "Deep Reinforcement Learning at the Edge of the
  Statistical Precipice" (NeurIPS 2021): the interquartile mean (IQM), the probability of
  improvement and performance profiles, each with percentile intervals from the stratified
  bootstrap (runs are resampled with replacement within each task, independently per task).
  ``rliable`` does not install beside our pins, so the bootstrap is :func:`scipy.stats.bootstrap`,
  whose independent resampling of several samples (``paired=False``) *is* the stratified bootstrap.

Every function is batched over its inputs; no per-sample Python loops.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np

Alternative = Literal["two-sided", "less", "greater"]

ALPHA = 0.05
"""Significance level of every verdict."""

BOOTSTRAP_RESAMPLES = 5000
"""Bootstrap resamples (rliable's default is 2000 for IQM intervals; more makes the percentile
interval's Monte-Carlo error smaller than its printed digits)."""

BOOTSTRAP_SEED = 0
"""Seed of the bootstrap, so that a report is the same every time it is printed."""


def t_quantile_975(df: float | np.ndarray) -> np.ndarray:
    """``t_{0.975, df}``, the two-sided 95 % quantile of Student's t."""
    from scipy.special import stdtrit

    return stdtrit(df, 0.975)


def mean_and_ci95(values: np.ndarray | Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of the 95 % Student-t confidence interval of the mean.

    :param values: the sample (any shape; flattened).
    :return: ``(mean, t_{0.975,n-1} · s / √n)``; the half-width is NaN for fewer than two values.
    """
    values = np.asarray(values, dtype=float).ravel()
    count = values.size
    if count < 2:
        return (float(values.mean()) if count else float("nan")), float("nan")
    half_width = t_quantile_975(count - 1) * values.std(ddof=1) / np.sqrt(count)
    return float(values.mean()), float(half_width)


def sd_from_ci95(half_width: float, count: int) -> float:
    """Sample standard deviation behind a published 95 % t half-width: ``hw · √n / t_{0.975,n−1}``."""
    return float(half_width * np.sqrt(count) / t_quantile_975(count - 1))


@dataclass(frozen=True)
class TestResult:
    """Outcome of a test: its name, the value of its statistic and the p-value."""

    name: str
    statistic: float
    p_value: float


def welch_from_stats(mean_a: float, sd_a: float, n_a: int, mean_b: float, sd_b: float, n_b: int,
                     alternative: Alternative = "two-sided") -> TestResult:
    """Welch's unequal-variance t-test of ``μ_a = μ_b`` from summary statistics.

    ``t = (x̄_a − x̄_b) / √(s_a²/n_a + s_b²/n_b)`` with the Welch–Satterthwaite degrees of freedom
    ``ν = (s_a²/n_a + s_b²/n_b)² / ((s_a²/n_a)²/(n_a − 1) + (s_b²/n_b)²/(n_b − 1))``, as
    :func:`scipy.stats.ttest_ind_from_stats` with ``equal_var=False`` (written out: it is called
    thousands of times by the claim checks). Where both samples have
    zero spread the test is decided exactly: p = 1 for equal means, 0 otherwise (in the
    direction ``alternative`` names).

    :param alternative: ``less`` tests ``μ_a < μ_b``, ``greater`` tests ``μ_a > μ_b``.
    """
    from scipy.special import stdtr

    difference = mean_a - mean_b
    if sd_a == 0 and sd_b == 0:
        holds = {"two-sided": difference != 0, "less": difference < 0, "greater": difference > 0}[alternative]
        return TestResult("welch_t", float(np.sign(difference) * np.inf) if difference else 0.0,
                          0.0 if holds else 1.0)
    standard_error, df = _welch_error_and_df(sd_a**2 / n_a, n_a, sd_b**2 / n_b, n_b)
    t = difference / standard_error
    p_value = {"two-sided": 2 * stdtr(df, -abs(t)), "less": stdtr(df, t), "greater": stdtr(df, -t)}[alternative]
    return TestResult("welch_t", float(t), float(p_value))


def _welch_error_and_df(var_a: float, n_a: int, var_b: float, n_b: int) -> tuple[float, float]:
    """Standard error ``√(v_a + v_b)`` of a difference of means and its Welch–Satterthwaite degrees
    of freedom ``(v_a + v_b)² / (v_a²/(n_a − 1) + v_b²/(n_b − 1))``, from the variances of the
    means ``v = s²/n``."""
    return float(np.sqrt(var_a + var_b)), float((var_a + var_b) ** 2 / (var_a**2 / (n_a - 1) + var_b**2 / (n_b - 1)))


def welch(a: np.ndarray, b: np.ndarray, alternative: Alternative = "two-sided") -> TestResult:
    """Welch's t-test of two samples (see :func:`welch_from_stats`)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return welch_from_stats(a.mean(), a.std(ddof=1), a.size, b.mean(), b.std(ddof=1), b.size, alternative)


def boschloo(successes_a: int, n_a: int, successes_b: int, n_b: int,
             alternative: Alternative = "two-sided") -> TestResult:
    """Boschloo's exact unconditional test of two binomial proportions ``p_a = p_b``.

    Each side is a fixed number of independent trials (our seeds, the thesis' 25 trials), so
    only the group sizes are fixed by design. Fisher's exact test conditions on the total number
    of successes as well and is conservative in this design; Boschloo's test uses Fisher's
    p-value as its statistic but maximises over the nuisance proportion instead of conditioning,
    which keeps it exact (size ≤ α) and makes it uniformly more powerful than Fisher's
    (:func:`scipy.stats.boschloo_exact`). Where both groups have only successes or only failures
    the samples cannot differ: p = 1.

    :param alternative: ``less`` tests ``p_a < p_b``, ``greater`` tests ``p_a > p_b``.
    """
    return TestResult("boschloo", *_boschloo(int(successes_a), int(n_a), int(successes_b), int(n_b), alternative))


@lru_cache(maxsize=4096)
def _boschloo(successes_a: int, n_a: int, successes_b: int, n_b: int, alternative: str) -> tuple[float, float]:
    from scipy import stats

    table = np.array([[successes_a, successes_b], [n_a - successes_a, n_b - successes_b]])
    if (table.sum(axis=1) == 0).any():  # no successes at all, or no failures at all
        return float("nan"), 1.0
    result = stats.boschloo_exact(table, alternative=alternative)
    return float(result.statistic), float(min(1.0, result.pvalue))


# --- differences with 95 % intervals (how large a difference the data exclude) ------------------


@dataclass(frozen=True)
class Difference:
    """A difference ``b − a`` of two samples' means or proportions and its 95 % confidence interval."""

    estimate: float
    low: float
    high: float


def welch_difference_ci95(a: np.ndarray, b: np.ndarray) -> Difference:
    """``x̄_b − x̄_a`` with the 95 % Welch interval ``± t_{0.975,ν} √(s_a²/n_a + s_b²/n_b)``, ν the
    Welch–Satterthwaite degrees of freedom (:func:`_welch_error_and_df`); the interval that
    :func:`scipy.stats.ttest_ind` with ``equal_var=False`` reports. Samples without spread give a
    zero-width interval."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    difference = float(b.mean() - a.mean())
    var_a, var_b = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    if var_a + var_b == 0:
        return Difference(difference, difference, difference)
    standard_error, df = _welch_error_and_df(var_a, a.size, var_b, b.size)
    half_width = float(t_quantile_975(df) * standard_error)
    return Difference(difference, difference - half_width, difference + half_width)


def wilson_ci95(successes: int, n: int) -> tuple[float, float]:
    """Wilson's score interval (95 %, no continuity correction) of a binomial proportion:
    ``(p̂ + z²/2n ± z √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n)``."""
    return wilson_ci(successes, n, 0.95)


def wilson_ci(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson's score interval of a binomial proportion at ``confidence`` (two-sided; see
    :func:`wilson_ci95`)."""
    from scipy.special import ndtri

    return _wilson(successes, n, float(ndtri(0.5 + confidence / 2)))


def _wilson(successes: int, n: int, z: float) -> tuple[float, float]:
    p = successes / n
    centre, spread = p + z**2 / (2 * n), z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    return float((centre - spread) / (1 + z**2 / n)), float((centre + spread) / (1 + z**2 / n))


def newcombe_difference_ci95(successes_a: int, n_a: int, successes_b: int, n_b: int) -> Difference:
    """``p̂_b − p̂_a`` with Newcombe's hybrid score interval (Newcombe 1998, method 10): with the
    Wilson intervals ``(l_a, u_a)`` and ``(l_b, u_b)``,
    ``[d − √((p̂_b − l_b)² + (u_a − p̂_a)²),  d + √((u_b − p̂_b)² + (p̂_a − l_a)²)]``. Unlike the Wald
    interval it stays inside [−1, 1] and keeps its width at rates of 0 or 100 %, which five seeds
    often give."""
    return newcombe_difference_ci(successes_a, n_a, successes_b, n_b, 0.95)


def newcombe_difference_ci(successes_a: int, n_a: int, successes_b: int, n_b: int,
                           confidence: float = 0.95) -> Difference:
    """:func:`newcombe_difference_ci95` at ``confidence`` (two-sided)."""
    from scipy.special import ndtri

    z = float(ndtri(0.5 + confidence / 2))
    return Difference(*_newcombe(successes_a, n_a, successes_b, n_b, z))


def _newcombe(successes_a: int, n_a: int, successes_b: int, n_b: int, z: float) -> tuple[float, float, float]:
    """``(d, low, high)`` of Newcombe's interval built from Wilson intervals with quantile ``z``."""
    p_a, p_b = successes_a / n_a, successes_b / n_b
    (l_a, u_a), (l_b, u_b) = _wilson(successes_a, n_a, z), _wilson(successes_b, n_b, z)
    difference = p_b - p_a
    return (float(difference), float(difference - np.hypot(p_b - l_b, u_a - p_a)),
            float(difference + np.hypot(u_b - p_b, p_a - l_a)))


# --- equivalence: two one-sided tests (TOST) against a margin ------------------------------------


@dataclass(frozen=True)
class Equivalence:
    """Two one-sided tests of ``|μ_b − μ_a| < margin`` (Schuirmann 1987).

    :param difference: the estimate ``b − a`` with its ``1 − 2α`` (90 %) interval: equivalence at
        level α holds exactly when that interval lies inside ``(−margin, margin)``.
    :param p_value: the TOST p-value, the larger of the two one-sided p-values.
    :param detectable: the smallest difference the two-sided difference test at α detects with
        80 % power, ``(q_{1−α/2} + q_{0.8}) · SE`` (its standard error read from the 95 % interval).
    """

    name: str
    margin: float
    difference: Difference
    p_value: float
    detectable: float

    @property
    def holds(self) -> bool:
        return self.p_value < ALPHA


POWER = 0.8
"""Power at which :attr:`Equivalence.detectable` is the smallest detectable difference."""


def welch_equivalence(mean_a: float, sd_a: float, n_a: int, mean_b: float, sd_b: float, n_b: int,
                      margin: float) -> Equivalence:
    """TOST of ``|μ_b − μ_a| < margin`` with Welch's t (summary statistics, as :func:`welch_from_stats`):
    ``p = max(P(T ≥ (d + δ)/SE), P(T ≤ (d − δ)/SE))`` with Welch–Satterthwaite degrees of freedom."""
    from scipy.special import stdtrit

    difference = mean_b - mean_a
    lower = welch_from_stats(mean_b + margin, sd_b, n_b, mean_a, sd_a, n_a, "greater").p_value  # H1: d > −δ
    upper = welch_from_stats(mean_b - margin, sd_b, n_b, mean_a, sd_a, n_a, "less").p_value  # H1: d < δ
    if sd_a == 0 and sd_b == 0:
        interval, detectable = Difference(difference, difference, difference), 0.0
    else:
        error, df = _welch_error_and_df(sd_a**2 / n_a, n_a, sd_b**2 / n_b, n_b)
        half = float(stdtrit(df, 1 - ALPHA)) * error
        interval = Difference(float(difference), float(difference - half), float(difference + half))
        detectable = float((stdtrit(df, 1 - ALPHA / 2) + stdtrit(df, POWER)) * error)
    return Equivalence("welch_tost", float(margin), interval, float(max(lower, upper)), detectable)


def newcombe_equivalence(successes_a: int, n_a: int, successes_b: int, n_b: int, margin: float) -> Equivalence:
    """TOST of ``|p_b − p_a| < margin`` for two proportions by inverting Newcombe's hybrid score interval:
    each one-sided p-value is the α at which the one-sided ``1 − α`` Newcombe bound meets ``∓margin``
    (found by bisection in the normal quantile; the bound is monotone in it), so that equivalence at
    α = 0.05 is exactly "the 90 % Newcombe interval lies inside ``(−margin, margin)``"."""
    counts = (int(successes_a), int(n_a), int(successes_b), int(n_b))
    return _score_interval_tost("newcombe_tost", lambda z: _newcombe(*counts, z), margin)


def _score_interval_tost(name: str, interval: Callable[[float], tuple[float, float, float]],
                         margin: float) -> Equivalence:
    """TOST by inverting a two-sided score interval ``interval(z) = (d, low, high)`` (normal quantile ``z``):
    each one-sided p-value is the α at which the one-sided ``1 − α`` bound meets ``∓margin`` (bisection
    in ``z``; the bounds are monotone in it)."""
    from scipy.special import ndtr, ndtri

    def bound(z: float, side: int) -> float:  # one-sided bound at quantile z (z < 0: beyond the estimate)
        _, low, high = interval(abs(z))
        return (low if (z >= 0) == (side < 0) else high)

    def p_one_sided(side: int) -> float:  # side −1: H1 d > −δ (lower bound above −δ); +1: d < δ
        target = side * margin
        inside = (lambda z: bound(z, side) > target) if side < 0 else (lambda z: bound(z, side) < target)
        lo, hi = -12.0, 12.0
        if not inside(lo):
            return 1.0
        if inside(hi):
            return float(ndtr(-hi))
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if inside(mid) else (lo, mid)
        return float(ndtr(-lo))

    narrow, wide = interval(float(ndtri(1 - ALPHA))), interval(float(ndtri(1 - ALPHA / 2)))
    z = float(ndtri(1 - ALPHA / 2))
    detectable = float((z + ndtri(POWER)) * (wide[2] - wide[1]) / (2 * z))
    return Equivalence(name, float(margin), Difference(*narrow), max(p_one_sided(-1), p_one_sided(1)), detectable)


# --- paired samples: both sides ran the same seeds (the same trials) --------------------------------


def paired_t(differences: np.ndarray) -> TestResult:
    """The paired t-test of ``E[b − a] = 0`` from the per-seed differences ``b_s − a_s``:
    ``t = d̄ / (s_d/√n)``, n − 1 degrees of freedom (:func:`scipy.stats.ttest_rel`). Differences
    without spread are decided exactly: p = 1 where they are all 0, else 0."""
    from scipy.special import stdtr

    d = np.asarray(differences, dtype=float)
    sd = d.std(ddof=1)
    if sd == 0:
        return TestResult("paired_t", float(np.sign(d.mean()) * np.inf) if d.mean() else 0.0,
                          0.0 if d.mean() else 1.0)
    t = d.mean() / (sd / np.sqrt(d.size))
    return TestResult("paired_t", float(t), float(2 * stdtr(d.size - 1, -abs(t))))


def paired_difference_ci95(differences: np.ndarray) -> Difference:
    """``d̄`` with the 95 % paired t interval ``± t_{0.975,n−1} s_d / √n``."""
    mean, half = mean_and_ci95(differences)
    half = 0.0 if np.isnan(half) else half
    return Difference(mean, mean - half, mean + half)


def paired_equivalence(differences: np.ndarray, margin: float) -> Equivalence:
    """TOST of ``|E[b − a]| < margin`` on the per-seed differences: ``p = max(P(T ≥ (d̄ + δ)/SE),
    P(T ≤ (d̄ − δ)/SE))``, ``SE = s_d/√n``, n − 1 degrees of freedom."""
    from scipy.special import stdtr, stdtrit

    d = np.asarray(differences, dtype=float)
    mean, error, df = float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)), d.size - 1
    if error == 0:
        inside = abs(mean) < margin
        return Equivalence("paired_tost", float(margin), Difference(mean, mean, mean), 0.0 if inside else 1.0, 0.0)
    p = max(float(stdtr(df, -(mean + margin) / error)), float(stdtr(df, (mean - margin) / error)))
    half = float(stdtrit(df, 1 - ALPHA)) * error
    detectable = float((stdtrit(df, 1 - ALPHA / 2) + stdtrit(df, POWER)) * error)
    return Equivalence("paired_tost", float(margin), Difference(mean, mean - half, mean + half), p, detectable)


def mcnemar_exact(only_a: int, only_b: int) -> TestResult:
    """McNemar's exact test of equal success rates on paired trials: under ``p_a = p_b`` each discordant
    pair (success on one side only) is on either side with probability ½, so the count of ``only_b`` among
    the ``only_a + only_b`` discordant pairs is Binomial(·, ½) (:func:`scipy.stats.binomtest`, two-sided).
    No discordant pair: p = 1."""
    from scipy.stats import binomtest

    discordant = int(only_a) + int(only_b)
    if discordant == 0:
        return TestResult("mcnemar_exact", 0.0, 1.0)
    return TestResult("mcnemar_exact", float(only_b), float(binomtest(int(only_b), discordant, 0.5).pvalue))


def tango_difference_ci95(both: int, only_a: int, only_b: int, neither: int) -> Difference:
    """``p̂_b − p̂_a`` of paired trials with Tango's asymptotic score interval (Tango 1998, *Statistics in
    Medicine* 17:891; recommended for small samples by Fagerland, Lydersen & Laake 2014): the ``Δ₀`` that
    :func:`tango_score` does not reject at the two-sided 5 % level. Unlike Newcombe's paired hybrid interval it
    stays wide where few pairs are discordant (0 of 5: about ± 43 pp), and unlike the Wald interval it is
    defined at every table.

    :param both: pairs with success on both sides; ``only_a``, ``only_b``: on one side only; ``neither``.
    """
    from scipy.special import ndtri

    return Difference(*_tango_interval((int(both), int(only_a), int(only_b), int(neither)), float(ndtri(0.975))))


def tango_equivalence(both: int, only_a: int, only_b: int, neither: int, margin: float) -> Equivalence:
    """TOST of ``|p_b − p_a| < margin`` for paired trials by inverting Tango's score interval (as
    :func:`newcombe_equivalence` inverts Newcombe's): equivalence at α = 0.05 is exactly "the 90 % Tango
    interval lies inside ``(−margin, margin)``"."""
    table = (int(both), int(only_a), int(only_b), int(neither))
    return _score_interval_tost("tango_tost", lambda z: _tango_interval(table, z), margin)


def tango_score(both: int, only_a: int, only_b: int, neither: int, delta: float) -> float:
    """Tango's score statistic of ``H₀: p_b − p_a = Δ₀`` on paired trials (f = ``only_a``, g = ``only_b``):
    ``T = (g − f − nΔ₀) / √(n (2 q̃ + Δ₀(1 − Δ₀)))`` with ``q̃`` the maximum-likelihood estimate of the
    probability of ``only_a`` under ``H₀``, ``q̃ = (√(B² − 4AC) − B) / 2A``, ``A = 2n``,
    ``B = −g − f + (2n − g + f)Δ₀``, ``C = −f Δ₀ (1 − Δ₀)``. Decreasing in ``Δ₀``; 0 at the estimate where
    no pair is discordant."""
    f, g = int(only_a), int(only_b)
    n = int(both) + f + g + int(neither)
    a, b, c = 2 * n, -g - f + (2 * n - g + f) * delta, -f * delta * (1 - delta)
    q = (np.sqrt(max(b * b - 4 * a * c, 0.0)) - b) / (2 * a)
    numerator, variance = g - f - n * delta, n * (2 * q + delta * (1 - delta))
    if variance <= 0:
        return 0.0 if numerator == 0 else float(np.sign(numerator) * np.inf)
    return float(numerator / np.sqrt(variance))


def _tango_interval(table: tuple[int, int, int, int], z: float) -> tuple[float, float, float]:
    """``(d, low, high)``: the ``Δ₀`` in [−1, 1] with ``|T(Δ₀)| ≤ z`` (bisection on each side of ``d``)."""
    both, f, g, neither = table
    estimate = (g - f) / (both + f + g + neither)

    def edge(outer: float) -> float:  # where |T(Δ₀)| crosses z between the estimate and ``outer``
        inner = estimate
        if abs(tango_score(*table, outer)) <= z:
            return outer
        for _ in range(60):
            middle = (inner + outer) / 2
            inside = abs(tango_score(*table, middle)) <= z
            inner, outer = (middle, outer) if inside else (inner, middle)
        return inner

    return float(estimate), float(edge(-1.0)), float(edge(1.0))


# --- robust aggregates (Agarwal et al. 2021) ---------------------------------------------------


def interquartile_mean(scores: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean of the middle 50 % of ``scores`` along ``axis``: ``⌊n/4⌋`` values are cut at each end
    (:func:`scipy.stats.trim_mean` with proportion 0.25, as rliable's ``aggregate_iqm``)."""
    from scipy import stats

    return stats.trim_mean(scores, 0.25, axis=axis)


def stratified_bootstrap_ci(tasks: Sequence[np.ndarray], statistic: Callable[..., np.ndarray],
                            resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Percentile 95 % interval of ``statistic(*tasks, axis=-1)`` under the stratified bootstrap.

    :param tasks: one 1-D array of run scores per stratum (task); each is resampled with
        replacement on its own, keeping its size.
    :param statistic: vectorised over the resample axis ``axis``; may return an array.
    :return: ``(low, high)``; NaN where some stratum has fewer than two runs.
    """
    from scipy import stats

    tasks = [np.asarray(t, dtype=float) for t in tasks]
    if any(t.size < 2 for t in tasks):
        shape = np.shape(statistic(*tasks, axis=-1))
        return np.full(shape, np.nan), np.full(shape, np.nan)
    result = stats.bootstrap(tuple(tasks), statistic, n_resamples=resamples, vectorized=True, paired=False,
                             axis=-1, confidence_level=0.95, method="percentile", rng=np.random.default_rng(seed))
    return np.asarray(result.confidence_interval.low), np.asarray(result.confidence_interval.high)


def _pooled_iqm(*tasks: np.ndarray, axis: int = -1) -> np.ndarray:
    return interquartile_mean(np.concatenate(tasks, axis=axis), axis=axis)


def iqm_with_ci(tasks: Sequence[np.ndarray]) -> tuple[float, float, float]:
    """IQM of all runs of all tasks, with its stratified-bootstrap 95 % interval.

    :return: ``(iqm, low, high)``.
    """
    tasks = [np.asarray(t, dtype=float) for t in tasks]
    low, high = stratified_bootstrap_ci(tasks, _pooled_iqm)
    return float(_pooled_iqm(*tasks)), float(low), float(high)


def _improvement(*pairs: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean over tasks of ``P(X > Y) + ½ P(X = Y)``; ``pairs`` alternate ``x_1, y_1, x_2, y_2, …``."""
    probabilities = []
    for x, y in zip(pairs[::2], pairs[1::2], strict=True):
        x, y = np.moveaxis(x, axis, -1)[..., :, None], np.moveaxis(y, axis, -1)[..., None, :]
        probabilities.append(((x > y) + 0.5 * (x == y)).mean(axis=(-2, -1)))
    return np.mean(probabilities, axis=0)


def probability_of_improvement(x_tasks: Sequence[np.ndarray], y_tasks: Sequence[np.ndarray]
                               ) -> tuple[float, float, float]:
    """Probability that a run of X scores above a run of Y on a task, averaged over tasks.

    Per task this is the Mann–Whitney statistic ``U / (n_x n_y)`` (ties count one half); the
    interval resamples the runs of X and of Y within every task independently (Agarwal et al.).

    :param x_tasks: X's run scores, one array per task; ``y_tasks`` likewise, in the same task order.
    :return: ``(probability, low, high)``.
    """
    pairs = [np.asarray(a, dtype=float) for xy in zip(x_tasks, y_tasks, strict=True) for a in xy]
    low, high = stratified_bootstrap_ci(pairs, _improvement)
    return float(_improvement(*pairs)), float(low), float(high)


def performance_profile(tasks: Sequence[np.ndarray], thresholds: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-score distribution: the fraction of runs scoring above each threshold τ, averaged over
    tasks, with stratified-bootstrap 95 % bands (Agarwal et al., "performance profiles").

    :return: ``(profile, low, high)``, each of the shape of ``thresholds``.
    """
    thresholds = np.asarray(thresholds, dtype=float)

    def profile(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        fractions = [(np.moveaxis(s, axis, -1)[..., None, :] > thresholds[:, None]).mean(-1) for s in samples]
        return np.moveaxis(np.mean(fractions, axis=0), -1, 0)  # (τ, ...) as bootstrap expects

    tasks = [np.asarray(t, dtype=float) for t in tasks]
    low, high = stratified_bootstrap_ci(tasks, profile)
    return profile(*tasks), low, high
