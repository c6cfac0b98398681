"""Generic report renderer: a table to terminal, Markdown, LaTeX or CSV, its records to JSON.

Every report (entropy, success, performance, action norm, improvement, claims) builds a
:class:`Report`: a DataFrame of display strings, the same content as JSON records
(``docs/reproduction.md`` documents their fields) and notes (which runs are shown, the
verdict summary). Formats therefore behave the same for all reports. Notes follow the table
in the terminal and Markdown formats; for CSV, LaTeX and JSON, whose output other programs
read, they go to standard error.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from typing import Literal

import pandas as pd

from taskexp.errors import TaskexpError

Format = Literal["terminal", "markdown", "latex", "csv", "json"]
FORMATS = ("terminal", "markdown", "latex", "csv", "json")
TABLE_FORMATS = ("terminal", "markdown", "latex", "csv")


def _markdown_cell(value) -> str:
    """A table cell's text with the characters that would end the cell or the row escaped."""
    return str(value).replace("|", "\\|").replace("\n", " ")


def _markdown(frame: pd.DataFrame, title: str | None) -> str:
    header = "| " + " | ".join(map(_markdown_cell, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(map(_markdown_cell, row)) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(([f"**{title}**", ""] if title else []) + [header, rule, *body]) + "\n"


def _latex_escape(text: str) -> str:
    for char, escaped in (("\\", r"\textbackslash{}"), ("%", r"\%"), ("&", r"\&"), ("_", r"\_"), ("#", r"\#")):
        text = text.replace(char, escaped)
    return text.replace("±", r"$\pm$")


def _latex(frame: pd.DataFrame, title: str | None) -> str:
    lines = [r"\begin{table}[h]", r"\centering", r"\begin{tabular}{" + "l" * len(frame.columns) + "}", r"\hline",
             " & ".join(_latex_escape(str(c)) for c in frame.columns) + r" \\", r"\hline"]
    lines += [" & ".join(_latex_escape(str(v)) for v in row) + r" \\" for row in frame.itertuples(index=False)]
    lines += [r"\hline", r"\end{tabular}"]
    if title:
        lines.append(r"\caption{" + _latex_escape(title) + "}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def _terminal(frame: pd.DataFrame, title: str | None) -> str:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(title) if title else None)
    for column in frame.columns:
        table.add_column(escape(str(column)), justify="right")
    for row in frame.itertuples(index=False):
        table.add_row(*(escape(str(value)) for value in row))
    buffer = io.StringIO()
    Console(file=buffer, width=200, force_terminal=False).print(table)
    return buffer.getvalue()


def render(frame: pd.DataFrame, fmt: str, title: str | None = None) -> str:
    """Render ``frame`` (cells already formatted as strings) in one of the table formats."""
    if fmt == "csv":
        return frame.to_csv(index=False)
    renderers = {"terminal": _terminal, "markdown": _markdown, "latex": _latex}
    if fmt not in renderers:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(TABLE_FORMATS)}")
    return renderers[fmt](frame, title)


def json_safe(value):
    """``value`` with NaN and ±inf replaced by ``None`` and NumPy scalars by Python ones (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclass
class Report:
    """A rendered-to-be report.

    :param frame: the table, cells formatted as strings.
    :param records: the same content as JSON-ready dicts (``--format json``).
    :param title: table title.
    :param notes: lines that follow the table (selection of runs, verdict summary, legends).
    :param csv_frame: the CSV table where it differs from ``frame`` (e.g. with p-value columns).
    """

    frame: pd.DataFrame
    records: list[dict]
    title: str | None = None
    notes: list[str] = field(default_factory=list)
    csv_frame: pd.DataFrame | None = None


def render_report(report: Report, fmt: str) -> tuple[str, str]:
    """``(output, notes for standard error)`` of ``report`` in ``fmt`` (see the module docstring)."""
    if fmt not in FORMATS:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    notes = "".join(f"{line}\n" for line in report.notes)
    if fmt == "json":
        return json.dumps(json_safe(report.records), indent=2, ensure_ascii=False, allow_nan=False) + "\n", notes
    if fmt == "csv":
        return render(report.frame if report.csv_frame is None else report.csv_frame, fmt), notes
    text = render(report.frame, fmt, report.title)
    if fmt == "latex":
        return text, notes
    if fmt == "markdown":  # one paragraph per note
        return text + "".join(f"\n{line}\n" for line in report.notes), ""
    return text + ("\n" + notes if notes else ""), ""
