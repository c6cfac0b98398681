"""Does a cell of ours agree with the thesis' cell? (``taskexp report --compare thesis``)

The thesis reports, per cell, the mean and the 95 % half-width over 25 trials (performance,
action norm) or the success rate of 25 trials (Tables 4.1–4.6, A.1–A.6; "we accumulate the data
of 25 randomly initialized trials ... and provide averages and 95 % confidence intervals", §4.6.3).

Each cell gets one of four verdicts, and only the first claims sameness:

* **agrees** (✓): equivalence is shown. Two one-sided tests (TOST, Schuirmann 1987) at α = 0.05
  reject both "ours is lower by the margin or more" and "ours is higher by the margin or more";
  equivalently, the 90 % interval of the difference ours − thesis lies inside ``±margin``, and the
  difference test below does not reject;
* **differs** (✗): the two-sided difference test rejects equality at α = 0.05;
* **undecided** (?): neither: the data are compatible with equality *and* with a difference as
  large as the margin. Such a cell says nothing either way; the smallest difference the difference
  test would detect with 80 % power is given with it (``detectable_difference``);
* **not judged** (·): fewer than :data:`MIN_SEEDS` seeds of ours.

Tests (ours against the thesis' n = 25 trials, :data:`~taskexp.reporting.thesis.THESIS_TRIALS`):

* **performance, action norm**: Welch's t-test (difference) and Welch's TOST (equivalence). The
  thesis' standard deviation is reconstructed from its half-width, ``s = hw · √25 / t_{0.975,24}``
  (its intervals are read as Student-t intervals; spec A13).
* **success**: Boschloo's exact test of equal proportions (difference), ours ``k`` of ``n``
  against the thesis' ``round(rate · 25)`` of 25 (:func:`taskexp.stats.boschloo`), and a TOST on
  proportions by inverting Newcombe's hybrid score interval (:func:`taskexp.stats.newcombe_equivalence`).

Margins (:func:`margin`; chosen before looking at our results, one rule per metric):

* **success: ±10 percentage points.** 2.5 of the thesis' 25 trials; the thesis discusses
  differences of one Std or NSR step that are about this size (Tables A.1, A.4) as findings, so a
  wider margin would call findings "agreement". 25 trials resolve a rate only to about ±15–20 pp
  (95 % Wilson), so with 25 seeds of ours only rates of 0 % or 100 % on both sides can be shown
  equivalent; the rest is honestly *undecided*.
* **performance: ±10 % of the task's best thesis performance** (the largest performance the
  thesis' table reports for the environment: 90.3 for planar reaching). A fraction of the cell's
  own value would make cells near zero (NSR 99.9 %, about 2) impossible to match; the discounted
  return has no fixed scale otherwise.
* **action norm: ±10 % of the thesis cell's value** (a relative margin: norms are positive and
  scale with the Std, from about 0.3 to 1.3).

With n cells, about 0.05·n "differs" verdicts are expected by chance alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taskexp.reporting.thesis import THESIS_TRIALS, thesis_scale
from taskexp.stats import ALPHA, POWER, Equivalence, boschloo, newcombe_equivalence, sd_from_ci95, \
    welch_equivalence, welch_from_stats

MIN_SEEDS = 5
"""Fewest seeds of ours for a verdict."""

SUCCESS_MARGIN = 0.10
"""Equivalence margin of a success rate (absolute: 10 percentage points)."""
PERFORMANCE_MARGIN = 0.10
"""Equivalence margin of a performance: this fraction of the task's best thesis performance."""
ACTION_NORM_MARGIN = 0.10
"""Equivalence margin of an action norm: this fraction of the thesis cell's value."""

AGREE, DIFFER, UNDECIDED, NOT_JUDGED_VERDICT = "agree", "differ", "undecided", "not judged"
VERDICTS = (AGREE, DIFFER, UNDECIDED, NOT_JUDGED_VERDICT)
MARKS = {AGREE: "✓", DIFFER: "✗", UNDECIDED: "?", NOT_JUDGED_VERDICT: "·"}
LEGEND = (f"✓ agrees: equivalent within the margin (two one-sided tests, TOST, at α = {ALPHA:g}: the 90 % interval "
          f"of ours − thesis inside ± the margin); ✗ differs (difference test p-value < {ALPHA:g}: Welch's t-test "
          "for means, Boschloo's exact test for success rates); ? undecided (neither: more seeds needed; the "
          f"smallest difference detectable with {100 * POWER:.0f} % power is in the JSON, CSV and the cell's title); "
          f"· not judged (fewer than {MIN_SEEDS} seeds of ours). Margins: success ± {100 * SUCCESS_MARGIN:g} "
          f"percentage points, performance ± {100 * PERFORMANCE_MARGIN:g} % of the task's best thesis performance, "
          f"action norm ± {100 * ACTION_NORM_MARGIN:g} % of the thesis value (taskexp/reporting/verdicts.py)")


@dataclass(frozen=True)
class Verdict:
    """Outcome of the comparison of one cell.

    :param statistic: the difference test (``welch_t``, ``boschloo``); ``p_value`` its p-value.
    :param equivalence: the TOST against the margin (difference ours − thesis with its 90 % interval,
        TOST p-value, smallest detectable difference); ``None`` where not judged.
    """

    statistic: str | None
    p_value: float | None
    verdict: str
    equivalence: Equivalence | None = None

    @property
    def mark(self) -> str:
        return MARKS[self.verdict]

    def fields(self) -> dict:
        """The verdict's numbers for JSON and CSV records (``None`` where not judged)."""
        eq = self.equivalence
        return {"statistic": self.statistic, "p_value": self.p_value, "verdict": self.verdict,
                "margin": eq.margin if eq else None, "difference": eq.difference.estimate if eq else None,
                "difference_ci90_low": eq.difference.low if eq else None,
                "difference_ci90_high": eq.difference.high if eq else None,
                "tost_p_value": eq.p_value if eq else None,
                "detectable_difference": eq.detectable if eq else None}

    def describe(self, scale: float = 1.0, unit: str = "") -> str:
        """One line for a cell's hover title: difference, margin, both p-values, detectable difference
        (numbers times ``scale``, e.g. 100 for percentage points)."""
        eq = self.equivalence
        if eq is None or self.p_value is None:
            return f"not judged: fewer than {MIN_SEEDS} seeds of ours"

        def num(value: float) -> str:
            return f"{scale * value:+.3g}{unit}"

        return (f"{self.verdict}: ours − thesis = {num(eq.difference.estimate)} (90 % interval {num(eq.difference.low)}"
                f" to {num(eq.difference.high)}); margin ± {scale * eq.margin:.3g}{unit}; difference test "
                f"({self.statistic}) p-value {self.p_value:.3g}; TOST p-value {eq.p_value:.3g}; smallest difference "
                f"detectable with {100 * POWER:.0f} % power {scale * eq.detectable:.3g}{unit}")


NOT_JUDGED = Verdict(None, None, NOT_JUDGED_VERDICT)


def margin(metric: str, env: str, thesis_value: float) -> float:
    """The equivalence margin of a cell (module docstring): ``metric`` is the thesis' metric name
    (``success``, ``performance``, ``action_norm``)."""
    if metric == "success":
        return SUCCESS_MARGIN
    if metric == "performance":
        return PERFORMANCE_MARGIN * thesis_scale(env, "performance")
    if metric == "action_norm":
        return ACTION_NORM_MARGIN * abs(thesis_value)
    raise ValueError(f"no equivalence margin for metric {metric!r}")


def _decide(statistic: str, p_value: float, equivalence: Equivalence) -> Verdict:
    verdict = DIFFER if p_value < ALPHA else AGREE if equivalence.holds else UNDECIDED
    return Verdict(statistic, p_value, verdict, equivalence)


def judge_mean(values: np.ndarray, thesis_mean: float, thesis_ci95: float, margin: float,
               thesis_n: int = THESIS_TRIALS) -> Verdict:
    """Welch's t-test and Welch's TOST (``±margin``) of our runs' mean against the thesis' mean ±
    half-width over ``thesis_n`` trials."""
    values = np.asarray(values, dtype=float)
    if values.size < MIN_SEEDS or not math.isfinite(thesis_ci95):
        return NOT_JUDGED
    ours = (float(values.mean()), float(values.std(ddof=1)), values.size)
    thesis = (thesis_mean, sd_from_ci95(thesis_ci95, thesis_n), thesis_n)
    test = welch_from_stats(*ours, *thesis)
    return _decide(test.name, test.p_value, welch_equivalence(*thesis, *ours, margin))


def judge_success(successes: np.ndarray, thesis_rate: float, margin: float = SUCCESS_MARGIN,
                  thesis_n: int = THESIS_TRIALS) -> Verdict:
    """Boschloo's exact test and the Newcombe TOST (``±margin``) of our success count against the
    thesis' rate of ``thesis_n`` trials."""
    successes = np.asarray(successes, dtype=bool)
    if successes.size < MIN_SEEDS:
        return NOT_JUDGED
    k, n, thesis_k = int(successes.sum()), successes.size, round(thesis_rate * thesis_n)
    test = boschloo(k, n, thesis_k, thesis_n)
    return _decide(test.name, test.p_value, newcombe_equivalence(thesis_k, thesis_n, k, n, margin))


def counts(verdicts: list[Verdict]) -> dict[str, int]:
    """Cells per verdict, in :data:`VERDICTS` order."""
    return {name: sum(v.verdict == name for v in verdicts) for name in VERDICTS}


def summary_line(verdicts: list[Verdict], missing_thesis_cells: int = 0) -> str:
    """``k of n cells agree (equivalent within the margin), d differ, u undecided (m ... not judged)``."""
    count = counts(verdicts)
    judged = len(verdicts) - count[NOT_JUDGED_VERDICT]
    unjudged = count[NOT_JUDGED_VERDICT]
    line = (f"{count[AGREE]} of {judged} cells agree (equivalent within the margin, TOST at α = {ALPHA:g}), "
            f"{count[DIFFER]} differ, {count[UNDECIDED]} undecided ({unjudged} {_cells(unjudged)} with fewer than "
            f"{MIN_SEEDS} seeds of ours not judged)")
    if missing_thesis_cells:
        line += (f"; the thesis has {missing_thesis_cells} more {_cells(missing_thesis_cells)} of this table "
                 "that we have no runs for")
    return line


def _cells(count: int) -> str:
    return "cell" if count == 1 else "cells"
