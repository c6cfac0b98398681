"""Generic table renderer: one :class:`pandas.DataFrame` to terminal, Markdown, LaTeX or CSV.

Every report (entropy, success, performance, action norm) builds a DataFrame of display
strings and hands it here, so formats behave the same for all tables.
"""

from __future__ import annotations

import io
from typing import Literal

import pandas as pd

from taskexp.errors import TaskexpError

Format = Literal["terminal", "markdown", "latex", "csv"]
FORMATS = ("terminal", "markdown", "latex", "csv")


def _markdown(frame: pd.DataFrame, title: str | None) -> str:
    header = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(map(str, row)) + " |" for row in frame.itertuples(index=False)]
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
    """Render ``frame`` (cells already formatted as strings) in ``fmt``."""
    if fmt == "csv":
        return frame.to_csv(index=False)
    renderers = {"terminal": _terminal, "markdown": _markdown, "latex": _latex}
    if fmt not in renderers:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    return renderers[fmt](frame, title)
