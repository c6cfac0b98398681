"""Does a cell of ours agree with the thesis' cell? (``taskexp report --compare thesis``)

The thesis reports, per cell, the mean and the 95 % half-width over 25 trials (performance,
action norm) or the success rate of 25 trials (Tables 4.1–4.6, A.1–A.6; "we accumulate the data
of 25 randomly initialized trials ... and provide averages and 95 % confidence intervals", §4.6.3).

* **performance, action norm**: Welch's t-test of equal means. The thesis' standard deviation
  is reconstructed from its half-width: ``s = hw · √25 / t_{0.975,24}`` (its intervals are read as
  Student-t intervals; spec A13).
* **success**: Boschloo's exact test of equal proportions, ours ``k`` of ``n`` against the
  thesis' ``round(rate · 25)`` of 25 (:func:`taskexp.stats.boschloo`).

A cell *agrees* when the test does not reject equality at α = 0.05 and *disagrees* when it does.
Cells with fewer than :data:`MIN_SEEDS` seeds of ours are *not judged*. "Agrees" means "no
detectable difference at this sample size", not "shown equal": with 10 seeds a test has little
power, and with n cells about 0.05·n disagreements are expected by chance alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taskexp.reporting.thesis import THESIS_TRIALS
from taskexp.stats import ALPHA, boschloo, sd_from_ci95, welch_from_stats

MIN_SEEDS = 5
"""Fewest seeds of ours for a verdict."""

MARKS = {"agree": "✓", "disagree": "✗", "not judged": "·"}
LEGEND = (f"✓ agrees with the thesis, ✗ differs (p < {ALPHA:g}; Welch's t-test for means, Boschloo's exact test "
          f"for success rates), · not judged (fewer than {MIN_SEEDS} seeds of ours)")


@dataclass(frozen=True)
class Verdict:
    """Outcome of the comparison of one cell: the test's name, its p-value and the verdict."""

    statistic: str | None
    p_value: float | None
    verdict: str

    @property
    def mark(self) -> str:
        return MARKS[self.verdict]


NOT_JUDGED = Verdict(None, None, "not judged")


def _decide(name: str, p_value: float) -> Verdict:
    return Verdict(name, p_value, "agree" if p_value >= ALPHA else "disagree")


def judge_mean(values: np.ndarray, thesis_mean: float, thesis_ci95: float,
               thesis_n: int = THESIS_TRIALS) -> Verdict:
    """Welch's t-test of our runs' mean against the thesis' mean ± half-width over ``thesis_n`` trials."""
    values = np.asarray(values, dtype=float)
    if values.size < MIN_SEEDS:
        return NOT_JUDGED
    test = welch_from_stats(values.mean(), values.std(ddof=1), values.size,
                            thesis_mean, sd_from_ci95(thesis_ci95, thesis_n), thesis_n)
    return _decide(test.name, test.p_value)


def judge_success(successes: np.ndarray, thesis_rate: float, thesis_n: int = THESIS_TRIALS) -> Verdict:
    """Boschloo's exact test of our success count against the thesis' rate of ``thesis_n`` trials."""
    successes = np.asarray(successes, dtype=bool)
    if successes.size < MIN_SEEDS:
        return NOT_JUDGED
    test = boschloo(int(successes.sum()), successes.size, round(thesis_rate * thesis_n), thesis_n)
    return _decide(test.name, test.p_value)


def summary_line(verdicts: list[Verdict], missing_thesis_cells: int = 0) -> str:
    """``k of n cells agree at α = 0.05 (m cells with fewer than 5 seeds of ours not judged)``."""
    judged = [v for v in verdicts if v.verdict != "not judged"]
    agree = sum(v.verdict == "agree" for v in judged)
    unjudged = len(verdicts) - len(judged)
    line = (f"{agree} of {len(judged)} cells agree at α = {ALPHA:g} ({unjudged} {_cells(unjudged)} with "
            f"fewer than {MIN_SEEDS} seeds of ours not judged)")
    if missing_thesis_cells:
        line += (f"; the thesis has {missing_thesis_cells} more {_cells(missing_thesis_cells)} of this table "
                 "that we have no runs for")
    return line


def _cells(count: int) -> str:
    return "cell" if count == 1 else "cells"
