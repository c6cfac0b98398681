"""Success, performance and action-norm tables in the thesis' layout (Tables 4.1–4.6, A.1–A.6).

Layout, built from the methods present (no method names are assumed beyond
:mod:`taskexp.reporting.methods`):

* environments the thesis tabulates (planar and TIAGo reaching): rows are the initial Std
  (descending); the thesis' method (TAAS) has one column per NSR, then every other method
  present gets one column (``PPO``, ``RRL``, ``TSB (shifted)``, ...);
* other environments (the TIAGo shelf: no Std grid in the thesis): one row per method.

Each cell pools the seeds of one run group (:mod:`taskexp.reporting.runs`):

* success: the percentage of seeds whose evaluation was successful (mean return ≥ 100);
* performance (the discounted return, as the thesis' "cumulative, discounted reward") and
  action norm: the mean with a 95 % Student-t interval over seeds, ``82.8 (± 10.4)``; or, with
  ``stat="iqm"``, the interquartile mean with a stratified-bootstrap 95 % interval,
  ``90.9 (88.1–92.3)``.

``[n]`` is the number of seeds; ``–`` a missing cell. With ``compare=True`` each thesis column
is followed by the thesis' value and a verdict (:mod:`taskexp.reporting.verdicts`: ✓ agrees,
✗ differs, ? undecided, · not judged); in Markdown the verdict cell's title (hover text) gives the
difference, the margin, both p-values and the smallest detectable difference.

The CSV output is one row per cell with numbers in their own columns (:data:`CSV_COLUMNS`), not
the display strings: ``value``, ``ci95``, ``n`` of ours, the thesis' ``thesis_value``,
``thesis_ci95``, ``thesis_n`` and the verdict's fields (:meth:`Verdict.fields`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import THESIS_METHOD, Cell
from taskexp.reporting.render import Report
from taskexp.reporting.runs import Selection, bias_init_rank
from taskexp.reporting.thesis import THESIS_TRIALS, thesis_cells, thesis_value
from taskexp.reporting.verdicts import LEGEND, NOT_JUDGED, Verdict, judge_mean, judge_success, margin, summary_line
from taskexp.stats import iqm_with_ci, mean_and_ci95

TABLES = ("success", "performance", "action-norm")
METRICS = {"success": "success", "performance": "performance", "action-norm": "rms_action_norm"}
THESIS_METRIC = {"success": "success", "performance": "performance", "action-norm": "action_norm"}
TITLES = {"success": "success rate", "performance": "average performance (cumulative discounted reward)",
          "action-norm": "root mean squared action norm"}
DIGITS = {"performance": 1, "action-norm": 2}
STATS = ("mean", "iqm")
VERDICT_COLUMNS = ("statistic", "p_value", "verdict", "margin", "difference", "difference_ci90_low",
                   "difference_ci90_high", "tost_p_value", "detectable_difference")
CSV_COLUMNS = ("table", "env", "method", "std", "nsr", "value", "ci95", "n", "iqm", "iqm_low", "iqm_high",
               "thesis_value", "thesis_ci95", "thesis_n", *VERDICT_COLUMNS)
"""Columns of the CSV output (``iqm*`` only with ``stat="iqm"``, thesis and verdict columns only with
``compare=True``)."""


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def summarise(table: str, values: np.ndarray, stat: str = "mean") -> tuple[str, dict]:
    """Display text and ``ours`` record of one cell's values (one per seed)."""
    count = len(values)
    if count == 0:
        return "–", {"mean": None, "ci95": None, "n": 0}
    if table == "success":
        rate = float(np.mean(values))
        return f"{100 * rate:.0f} % [{count}]", {"mean": rate, "ci95": None, "n": count}
    digits = DIGITS[table]
    mean, ci = mean_and_ci95(values)
    record = {"mean": mean, "ci95": _number(ci), "n": count}
    if stat == "iqm":
        iqm, low, high = iqm_with_ci([values])
        record.update(iqm=iqm, iqm_low=_number(low), iqm_high=_number(high))
        interval = "" if count < 2 else f" ({low:.{digits}f}–{high:.{digits}f})"
        return f"{iqm:.{digits}f}{interval} [{count}]", record
    interval = "" if count < 2 else f" (± {ci:.{digits}f})"
    return f"{mean:.{digits}f}{interval} [{count}]", record


def _thesis(table: str, env: str, cell: Cell, values: np.ndarray
            ) -> tuple[dict | None, Verdict, str, str]:
    """The thesis' cell: record, verdict, display text and hover title; ``None`` where the thesis has no such cell."""
    metric = THESIS_METRIC[table]
    found = thesis_value(env, metric, cell.std, cell.nsr) if cell.method == THESIS_METHOD else None
    if found is None:
        return None, NOT_JUDGED, "–", ""
    value, ci = found
    record = {"mean": value, "ci95": _number(ci), "n": THESIS_TRIALS}
    if table == "success":
        verdict = judge_success(values, value, margin(metric, env, value))
        return record, verdict, f"{100 * value:.0f} % {verdict.mark}", verdict.describe(100, " pp")
    verdict = judge_mean(values, value, ci, margin(metric, env, value))
    digits = DIGITS[table]
    return record, verdict, f"{value:.{digits}f} (± {ci:.{digits}f}) {verdict.mark}", verdict.describe()


def _column_order(cell: Cell) -> tuple:
    return (cell.nsr is None, cell.method != THESIS_METHOD, cell.method, cell.nsr or 0.0,
            bias_init_rank(cell.bias_init), cell.option_key, cell.physics or "")


def _check_options(table: str, compare: bool, stat: str) -> None:
    if table not in METRICS:
        raise TaskexpError(f"unknown table {table!r}; choose one of: {', '.join(TABLES)}")
    if stat not in STATS:
        raise TaskexpError(f"--stat must be one of {', '.join(STATS)}, got {stat!r}")
    if stat == "iqm" and table == "success":
        raise TaskexpError("--stat iqm applies to the performance and action-norm tables; a success rate is a mean")
    if stat == "iqm" and compare:
        raise TaskexpError("--compare thesis tests means against the thesis' means; use --stat mean with it")


@dataclass
class _TableBuilder:
    """Fills the display rows, CSV rows and JSON records of one learning table, cell by cell."""

    selection: Selection
    table: str
    env: str
    compare: bool
    stat: str
    rows: list[dict] = field(default_factory=list)
    hovers: list[dict] = field(default_factory=list)
    keys: list[dict] = field(default_factory=list)
    marks: list[dict] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    verdicts: list[Verdict] = field(default_factory=list)
    compared: set[tuple[float | None, float | None]] = field(default_factory=set)
    _last_verdict: str = ""  # the verdict of the cell added last (the HTML cell's class)

    def add_row(self, row: dict, cells: list[tuple[str, Cell]]) -> None:
        hover = {name: "" for name in row}
        keys: dict = {name: None for name in row}
        marks = {name: "" for name in row}
        for name, cell in cells:
            self._add_cell(cell, row, hover, name)
            keys[name] = cell
            if f"{name} thesis" in row:
                keys[f"{name} thesis"] = cell
                marks[f"{name} thesis"] = self._last_verdict
        self.rows.append(row)
        self.hovers.append(hover)
        self.keys.append(keys)
        self.marks.append(marks)

    def _add_cell(self, cell: Cell, row: dict, hover: dict, name: str) -> None:
        values = self.selection.values(cell, METRICS[self.table])
        text, ours = summarise(self.table, values, self.stat)
        thesis, verdict, thesis_text, title = (_thesis(self.table, self.env, cell, values) if self.compare
                                               else (None, NOT_JUDGED, "–", ""))
        row[name], hover[name] = text, ""
        self._last_verdict = verdict.verdict
        if self.compare and cell.method == THESIS_METHOD:
            row[f"{name} thesis"], hover[f"{name} thesis"] = thesis_text, title
            if thesis is not None:
                self.verdicts.append(verdict)
                self.compared.add((cell.std, cell.nsr))
        if len(values) or thesis is not None:
            self.records.append({"table": self.table, "env": self.env, "method": cell.variant, "std": cell.std,
                                 "nsr": cell.nsr, "ours": ours, "thesis": thesis, **verdict.fields()})

    def csv_frame(self) -> pd.DataFrame:
        """One row per cell, numbers in their own columns (:data:`CSV_COLUMNS`)."""
        rows = []
        for record in self.records:
            ours, thesis = record["ours"], record["thesis"] or {}
            row = {key: record[key] for key in ("table", "env", "method", "std", "nsr")}
            row.update(value=ours["mean"], ci95=ours["ci95"], n=ours["n"])
            if self.stat == "iqm":
                row.update({key: ours.get(key) for key in ("iqm", "iqm_low", "iqm_high")})
            if self.compare:
                row.update(thesis_value=thesis.get("mean"), thesis_ci95=thesis.get("ci95"), thesis_n=thesis.get("n"))
                row.update({key: record[key] for key in VERDICT_COLUMNS})
            rows.append(row)
        columns = [c for c in CSV_COLUMNS if any(c in row for row in rows)] or list(CSV_COLUMNS[:8])
        return pd.DataFrame(rows, columns=columns)


def learning_report(selection: Selection, table: str, env: str, mode: str = "stochastic", compare: bool = False,
                    stat: str = "mean") -> Report:
    """The report ``table`` (success, performance or action-norm) of the selected runs."""
    _check_options(table, compare, stat)
    cells = selection.cells
    tabulated = thesis_cells(env, THESIS_METRIC[table])
    build = _TableBuilder(selection, table, env, compare, stat)
    if tabulated:  # the thesis' grid: Std rows, one column per NSR of its method, then the other methods
        columns = sorted({replace(c, std=None) for c in cells}, key=_column_order)
        for std in sorted({c.std for c in cells if c.std is not None}, reverse=True):
            build.add_row({"Std / NSR": f"{std:g}"},
                          [(column.column, replace(column, std=std))
                           for column in columns])
    else:  # one row per method
        with_nsr = any(c.nsr is not None for c in cells)
        for cell in cells:
            row = {"method": cell.column, "Std": f"{cell.std:g}"}
            if with_nsr:
                row["NSR %"] = "–" if cell.nsr is None else f"{cell.nsr:g}"
            build.add_row(row, [(TITLES[table].split(" (")[0], cell)])
    notes = list(selection.notes)
    if compare and tabulated:
        notes += [LEGEND, summary_line(build.verdicts, len(tabulated - build.compared))]
    elif compare:
        notes.append(f"the thesis reports no {table} table for {env}: nothing to compare")
    return Report(pd.DataFrame(build.rows), build.records, table_title(table, env, mode, stat), notes,
                  build.csv_frame(), hover=pd.DataFrame(build.hovers) if compare else None,
                  cells=pd.DataFrame(build.keys), verdicts=pd.DataFrame(build.marks) if compare else None)


def table_title(table: str, env: str, mode: str, stat: str = "mean") -> str:
    interval = ("IQM with stratified-bootstrap 95 % interval over seeds" if stat == "iqm"
                else "± = 95 % Student-t interval over seeds")
    return f"{env}: {TITLES[table]} ({mode} evaluation; [n] = seeds; {interval})"
