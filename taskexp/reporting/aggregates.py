"""Robust aggregates over runs (Agarwal et al., NeurIPS 2021): probability of improvement and
performance profiles, with stratified-bootstrap 95 % intervals (:mod:`taskexp.stats`).

A *task* here is one initial Std: the runs X and Y compared on it are the two cells at that
Std (the thesis' trials are drawn anew per cell, so the Std rows are the strata). A method
without a Std grid (the shelf) has one task.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import Cell, Selector, parse_selector
from taskexp.reporting.render import Report
from taskexp.reporting.runs import Selection
from taskexp.stats import performance_profile, probability_of_improvement

SCORES = {"performance": "performance", "success": "success", "action-norm": "rms_action_norm"}


def _score_column(metric: str) -> str:
    if metric not in SCORES:
        raise TaskexpError(f"--metric must be one of {', '.join(SCORES)}, got {metric!r}")
    return SCORES[metric]


def _cells(selection: Selection, selector: Selector, flag: str) -> dict[float | None, Cell]:
    """The cells ``selector`` names, by Std; one-line errors for none or several per Std."""
    by_std: dict[float | None, list[Cell]] = {}
    for cell in selection.matching(selector.matches):
        by_std.setdefault(cell.std, []).append(cell)
    if not by_std:
        raise TaskexpError(f"{flag} {selector}: no runs of this selection")
    for std, cells in by_std.items():
        if len(cells) > 1:
            raise TaskexpError(f"{flag} {selector} names {len(cells)} cells at Std {std:g} "
                               f"({'; '.join(c.label for c in cells)}); add nsr=... or bias_init=...")
    return {std: cells[0] for std, cells in by_std.items()}


def improvement_report(selection: Selection, env: str, a: str, b: str, metric: str = "performance") -> Report:
    """``P(X > Y)`` of the runs ``a`` over the runs ``b`` per Std and over all Stds they share.

    :param a: selector of X, e.g. ``taas:nsr=50``; ``b`` likewise.
    """
    column = _score_column(metric)
    x_selector, y_selector = parse_selector(a), parse_selector(b)
    x_cells, y_cells = _cells(selection, x_selector, "--a"), _cells(selection, y_selector, "--b")
    stds = sorted(set(x_cells) & set(y_cells), key=lambda s: -(s or 0.0))
    if not stds:
        raise TaskexpError(f"--a {a} and --b {b} have no Std in common")
    tasks = [(std, selection.values(x_cells[std], column), selection.values(y_cells[std], column)) for std in stds]
    entries = [(f"{std:g}", std, [x], [y]) for std, x, y in tasks]
    if len(tasks) > 1:
        entries.append(("all (mean over Stds)", None, [t[1] for t in tasks], [t[2] for t in tasks]))
    rows, records = [], []
    for label, std, xs, ys in entries:
        probability, low, high = probability_of_improvement(xs, ys)
        n_x, n_y = sum(map(len, xs)), sum(map(len, ys))
        rows.append({"Std": label,
                     "P(X > Y)": f"{probability:.2f}",
                     "95 % interval": "–" if np.isnan(low) else f"{low:.2f}–{high:.2f}",
                     "runs X / Y": f"{n_x} / {n_y}"})
        records.append({"table": "improvement", "env": env, "method": str(x_selector), "std": std,
                        "nsr": x_cells[stds[0]].nsr, "b": str(y_selector),
                        "ours": {"mean": probability, "ci95": None, "n": n_x, "low": low, "high": high, "n_b": n_y},
                        "thesis": None, "statistic": "probability_of_improvement", "p_value": None,
                        "verdict": "not judged"})
    title = (f"{env}: probability of improvement of X = {x_selector} over Y = {y_selector} in {metric} "
             f"(P(X > Y) + ½ P(X = Y); stratified-bootstrap 95 % interval; Agarwal et al. 2021)")
    return Report(pd.DataFrame(rows), records, title, list(selection.notes))


def profile_curves(selection: Selection, metric: str = "performance", points: int = 201
                   ) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, int]]]:
    """Performance profiles of every column of the selected cells (a method variant at one NSR),
    pooling its Stds as tasks.

    :return: ``(thresholds, {label: (profile, low, high, runs)})``.
    """
    column = _score_column(metric)
    scores = selection.runs[column].to_numpy(dtype=float)
    if scores.size == 0:
        raise TaskexpError("no runs to draw profiles of")
    thresholds = np.linspace(min(0.0, scores.min()), scores.max(), points)
    columns: dict[str, list[np.ndarray]] = {}
    for cell in selection.cells:
        label = replace(cell, std=None).label
        columns.setdefault(label, []).append(selection.values(cell, column))
    return thresholds, {label: (*performance_profile(tasks, thresholds), sum(map(len, tasks)))
                        for label, tasks in columns.items()}
