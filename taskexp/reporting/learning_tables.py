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
is followed by the thesis' value and a verdict (:mod:`taskexp.reporting.verdicts`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import THESIS_METHOD, Cell
from taskexp.reporting.render import Report
from taskexp.reporting.runs import Selection, bias_init_rank
from taskexp.reporting.thesis import THESIS_TRIALS, thesis_cells, thesis_value
from taskexp.reporting.verdicts import LEGEND, NOT_JUDGED, Verdict, judge_mean, judge_success, summary_line
from taskexp.stats import iqm_with_ci, mean_and_ci95

TABLES = ("success", "performance", "action-norm")
METRICS = {"success": "success", "performance": "performance", "action-norm": "rms_action_norm"}
THESIS_METRIC = {"success": "success", "performance": "performance", "action-norm": "action_norm"}
TITLES = {"success": "success rate", "performance": "average performance (cumulative discounted reward)",
          "action-norm": "root mean squared action norm"}
DIGITS = {"performance": 1, "action-norm": 2}
STATS = ("mean", "iqm")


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


def _thesis(table: str, env: str, cell: Cell, values: np.ndarray) -> tuple[dict | None, Verdict, str]:
    """The thesis' cell (record, verdict, display text); ``None`` where the thesis has no such cell."""
    found = thesis_value(env, THESIS_METRIC[table], cell.std, cell.nsr) if cell.method == THESIS_METHOD else None
    if found is None:
        return None, NOT_JUDGED, "–"
    value, ci = found
    record = {"mean": value, "ci95": _number(ci), "n": THESIS_TRIALS}
    if table == "success":
        verdict = judge_success(values, value)
        return record, verdict, f"{100 * value:.0f} % {verdict.mark}"
    verdict = judge_mean(values, value, ci)
    digits = DIGITS[table]
    return record, verdict, f"{value:.{digits}f} (± {ci:.{digits}f}) {verdict.mark}"


def _column_order(cell: Cell) -> tuple:
    return (cell.nsr is None, cell.method != THESIS_METHOD, cell.method, cell.nsr or 0.0,
            bias_init_rank(cell.bias_init))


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
    csv_rows: list[dict] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    verdicts: list[Verdict] = field(default_factory=list)
    compared: set[tuple[float | None, float | None]] = field(default_factory=set)

    def add_row(self, row: dict, cells: list[tuple[str, Cell]]) -> None:
        csv_row = dict(row)
        for name, cell in cells:
            self._add_cell(cell, row, csv_row, name)
        self.rows.append(row)
        self.csv_rows.append(csv_row)

    def _add_cell(self, cell: Cell, row: dict, csv_row: dict, name: str) -> None:
        values = self.selection.values(cell, METRICS[self.table])
        text, ours = summarise(self.table, values, self.stat)
        thesis, verdict, thesis_text = (_thesis(self.table, self.env, cell, values) if self.compare
                                        else (None, NOT_JUDGED, "–"))
        row[name] = csv_row[name] = text
        if self.compare and cell.method == THESIS_METHOD:
            row[f"{name} thesis"] = csv_row[f"{name} thesis"] = thesis_text
            csv_row[f"{name} p"] = verdict.p_value
            csv_row[f"{name} verdict"] = verdict.verdict if thesis is not None else None
            if thesis is not None:
                self.verdicts.append(verdict)
                self.compared.add((cell.std, cell.nsr))
        if len(values) or thesis is not None:
            self.records.append({"table": self.table, "env": self.env, "method": cell.variant, "std": cell.std,
                                 "nsr": cell.nsr, "ours": ours, "thesis": thesis, "statistic": verdict.statistic,
                                 "p_value": verdict.p_value, "verdict": verdict.verdict})


def learning_report(selection: Selection, table: str, env: str, mode: str = "stochastic", compare: bool = False,
                    stat: str = "mean") -> Report:
    """The report ``table`` (success, performance or action-norm) of the selected runs."""
    _check_options(table, compare, stat)
    cells = selection.cells
    tabulated = thesis_cells(env, THESIS_METRIC[table])
    build = _TableBuilder(selection, table, env, compare, stat)
    if tabulated:  # the thesis' grid: Std rows, one column per NSR of its method, then the other methods
        columns = sorted({Cell(c.method, None, c.nsr, c.bias_init) for c in cells}, key=_column_order)
        for std in sorted({c.std for c in cells if c.std is not None}, reverse=True):
            build.add_row({"Std / NSR": f"{std:g}"},
                          [(column.column, Cell(column.method, std, column.nsr, column.bias_init))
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
                  pd.DataFrame(build.csv_rows))


def table_title(table: str, env: str, mode: str, stat: str = "mean") -> str:
    interval = ("IQM with stratified-bootstrap 95 % interval over seeds" if stat == "iqm"
                else "± = 95 % Student-t interval over seeds")
    return f"{env}: {TITLES[table]} ({mode} evaluation; [n] = seeds; {interval})"
