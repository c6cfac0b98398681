"""Generic report renderer: a table to terminal, Markdown, LaTeX or CSV, its records to JSON.

Every report (entropy, success, performance, action norm, improvement, claims) builds a
:class:`Report`: a DataFrame of display strings, the same content as JSON records
(``docs/reproduction.md`` documents their fields) and notes (which runs are shown, the
verdict summary). Formats therefore behave the same for all reports. Notes follow the table
in the terminal and Markdown formats; for CSV, LaTeX and JSON, whose output other programs
read, they go to standard error.

* CSV carries numbers in their own columns: a report's ``csv_frame``, or else its records
  flattened (nested fields as ``ours_mean``, ``ours_ci95``, ...), never display strings.
* LaTeX is plain ASCII that compiles without extra packages: backslash and ``% & _ # $ { } ~ ^`` are escaped
  and the Unicode of the display strings (±, ✓, ‖, ², α, ...) becomes LaTeX (:data:`LATEX_SYMBOLS`).
* The terminal table fits the terminal's width (``$COLUMNS``; cells wrap); a report's
  ``footnote_columns`` (long texts such as a claim's source) become numbered footnotes there.
* Markdown cells with a ``hover`` text get it as their title (``<span title="...">``).
* HTML (:func:`render_html`) is a fragment: a ``<table>`` (cells with a ``hover`` text get it as their
  ``title``; verdict cells a class ``verdict verdict-agree|differ|undecided|not-judged`` and always a title)
  and the notes as paragraphs; ``taskexp site`` (:mod:`taskexp.reporting.site`) puts them into one page.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import textwrap
from dataclasses import dataclass, field
from typing import Literal

import pandas as pd

from taskexp.errors import TaskexpError

Format = Literal["terminal", "markdown", "latex", "csv", "json", "html"]
FORMATS = ("terminal", "markdown", "latex", "csv", "json", "html")
TABLE_FORMATS = ("terminal", "markdown", "latex", "csv")


def _markdown_cell(value) -> str:
    """A table cell's text with the characters that would end the cell or the row escaped."""
    return str(value).replace("|", "\\|").replace("\n", " ")


def _with_title(text: str, title: str) -> str:
    if not title:
        return text
    attribute = title.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")
    return f'<span title="{attribute}">{text}</span>'


def _markdown(frame: pd.DataFrame, title: str | None, hover: pd.DataFrame | None = None) -> str:
    header = "| " + " | ".join(map(_markdown_cell, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    titles = [[""] * len(frame.columns)] * len(frame) if hover is None else \
        hover.reindex(columns=frame.columns).fillna("").astype(str).to_numpy().tolist()
    body = ["| " + " | ".join(_markdown_cell(_with_title(str(value), tip))
                              for value, tip in zip(row, tips, strict=True)) + " |"
            for row, tips in zip(frame.itertuples(index=False), titles, strict=True)]
    return "\n".join(([f"**{title}**", ""] if title else []) + [header, rule, *body]) + "\n"


#: Unicode in display strings and its LaTeX (base LaTeX, no packages); anything else non-ASCII is written
#: as its code point, so that the output always compiles.
LATEX_SYMBOLS = {"±": r"$\pm$", "✓": r"$\surd$", "✗": r"$\times$", "×": r"$\times$", "·": r"$\cdot$",
                 "–": "--", "—": "---", "−": "$-$", "‖": r"$\|$", "²": r"$^2$", "³": r"$^3$", "ⁿ": r"$^n$",
                 "½": r"$\frac{1}{2}$", "α": r"$\alpha$", "μ": r"$\mu$", "σ": r"$\sigma$", "Δ": r"$\Delta$",
                 "≤": r"$\leq$", "≥": r"$\geq$", "≈": r"$\approx$", "→": r"$\to$", "…": r"\ldots{}", "§": r"\S{}",
                 "“": "``", "”": "''", "‘": "`", "’": "'", "√": r"$\surd$", "°": r"$^\circ$", "€": "EUR",
                 "\u00a0": "~", "\u2009": r"\,", "\u202f": r"\,"}


def latex_escape(text: str) -> str:
    """``text`` as LaTeX: special characters escaped, Unicode translated (:data:`LATEX_SYMBOLS`)."""
    specials = {"\\": r"\textbackslash{}", "%": r"\%", "&": r"\&", "_": r"\_", "#": r"\#", "$": r"\$",
                "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}
    out = []
    for char in str(text):
        if char in specials:
            out.append(specials[char])
        elif char in LATEX_SYMBOLS:
            out.append(LATEX_SYMBOLS[char])
        elif ord(char) > 127:
            out.append(f"[U+{ord(char):04X}]")
        else:
            out.append(char)
    return "".join(out)


def _latex(frame: pd.DataFrame, title: str | None) -> str:
    lines = [r"\begin{table}[h]", r"\centering", r"\begin{tabular}{" + "l" * len(frame.columns) + "}", r"\hline",
             " & ".join(latex_escape(str(c)) for c in frame.columns) + r" \\", r"\hline"]
    lines += [" & ".join(latex_escape(str(v)) for v in row) + r" \\" for row in frame.itertuples(index=False)]
    lines += [r"\hline", r"\end{tabular}"]
    if title:
        lines.append(r"\caption{" + latex_escape(title) + "}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


VERDICT_CLASSES = {"agree": "agree", "confirmed": "agree", "differ": "differ", "refuted": "differ",
                   "undecided": "undecided", "not judged": "not-judged", "not enough data": "not-judged"}
"""CSS class (``verdict-…``) of each verdict of the tables (:mod:`~taskexp.reporting.verdicts`) and of the claims
(:mod:`~taskexp.reporting.claims`)."""


def html_escape(text: object) -> str:
    """``text`` safe inside an HTML element or a double-quoted attribute."""
    return (str(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
            .replace("'", "&#x27;"))


def _frame_cells(frame: pd.DataFrame | None, like: pd.DataFrame, fill: object = "") -> list[list]:
    """``frame`` aligned to ``like``'s rows and columns as a list of rows (``fill`` where absent)."""
    if frame is None:
        return [[fill] * len(like.columns) for _ in range(len(like))]
    aligned = frame.reindex(columns=like.columns)
    return [[fill if value is None or (isinstance(value, float) and math.isnan(value)) else value for value in row]
            for row in aligned.itertuples(index=False)]


def render_html(report: Report, links: pd.DataFrame | None = None, table_id: str | None = None) -> str:
    """``report`` as an HTML fragment: title, table and notes. ``links``: an ``href`` per cell ("" for none),
    same columns as the frame; a verdict cell without a hover text gets its verdict as title."""
    frame = report.frame
    hovers = _frame_cells(report.hover, frame)
    verdicts = _frame_cells(report.verdicts, frame)
    hrefs = _frame_cells(links, frame)
    identifier = f' id="{html_escape(table_id)}"' if table_id else ""
    out = [f'<table class="report"{identifier}>']
    if report.title:
        out.append(f"<caption>{html_escape(report.title)}</caption>")
    out.append("<thead><tr>" + "".join(f"<th>{html_escape(c)}</th>" for c in frame.columns) + "</tr></thead>")
    out.append("<tbody>")
    for row, tips, marks, targets in zip(frame.itertuples(index=False), hovers, verdicts, hrefs, strict=True):
        cells = []
        for value, tip, mark, href in zip(row, tips, marks, targets, strict=True):
            attributes = ""
            if mark:
                kind = VERDICT_CLASSES.get(str(mark), "not-judged")
                attributes += f' class="verdict verdict-{kind}"'
                tip = tip or (f"{mark}: the thesis reports no value for this cell" if str(value).startswith("–")
                              else str(mark))
            if tip:
                attributes += f' title="{html_escape(tip)}"'
            text = html_escape(value)
            if href:
                text = f'<a href="{html_escape(href)}">{text}</a>'
            cells.append(f"<td{attributes}>{text}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    out += [f'<p class="note">{html_escape(line)}</p>' for line in report.notes]
    return "\n".join(out) + "\n"


def terminal_width() -> int:
    """The terminal's width: ``$COLUMNS`` where set, else the terminal's, else 200 (output to a pipe or a
    file: the width reports always had there, so that saved reports do not wrap)."""
    return max(40, shutil.get_terminal_size((200, 24)).columns)


def _terminal(frame: pd.DataFrame, title: str | None, width: int | None = None) -> str:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(title) if title else None)
    for column in frame.columns:
        table.add_column(escape(str(column)), justify="right", overflow="fold")
    for row in frame.itertuples(index=False):
        table.add_row(*(escape(str(value)) for value in row))
    buffer = io.StringIO()
    Console(file=buffer, width=width or terminal_width(), force_terminal=False).print(table)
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
    :param csv_frame: the CSV table, numbers in their own columns (default: the records flattened).
    :param hover: Markdown only: a title (hover text) per cell, same columns as ``frame`` ("" for none).
    :param footnote_columns: terminal only: columns moved out of the table into numbered footnotes.
    :param cells: the :class:`~taskexp.reporting.methods.Cell` each table cell shows (``None`` for none), same
        columns as ``frame``: the site links a cell to its runs (:mod:`taskexp.reporting.site`).
    :param verdicts: HTML only: the verdict of each verdict cell (``agree``, ``confirmed``, ...; "" for none),
        same columns as ``frame``: the cell's CSS class (:data:`VERDICT_CLASSES`).
    """

    frame: pd.DataFrame
    records: list[dict]
    title: str | None = None
    notes: list[str] = field(default_factory=list)
    csv_frame: pd.DataFrame | None = None
    hover: pd.DataFrame | None = None
    footnote_columns: tuple[str, ...] = ()
    cells: pd.DataFrame | None = None
    verdicts: pd.DataFrame | None = None


def flatten_records(records: list[dict]) -> pd.DataFrame:
    """``records`` as a table: nested dicts become ``parent_child`` columns, lists JSON text."""
    def flat(record: dict, prefix: str = "") -> dict:
        out: dict = {}
        for key, value in record.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                out.update(flat(value, f"{name}_"))
            else:
                out[name] = json.dumps(json_safe(value)) if isinstance(value, (list, tuple)) else value
        return out

    return pd.DataFrame([flat(json_safe(r)) for r in records])


def _terminal_report(report: Report, width: int) -> str:
    """The terminal table with ``footnote_columns`` as numbered footnotes, and the notes, wrapped to ``width``."""
    frame, footnotes = report.frame, []
    moved = [c for c in report.footnote_columns if c in frame.columns]
    if moved and not frame.empty:
        footnotes = [f"[{i}] " + "; ".join(f"{c}: {row[c]}" for c in moved) for i, (_, row) in
                     enumerate(frame.iterrows(), 1)]
        frame = frame.drop(columns=moved)
        frame.insert(0, "#", [f"[{i}]" for i in range(1, len(frame) + 1)])
    text = _terminal(frame, report.title, width)
    lines = [*footnotes, *report.notes]
    wrapped = [textwrap.fill(line, width, subsequent_indent="    ", break_on_hyphens=False, break_long_words=True)
               for line in lines]
    return text + ("\n" + "\n".join(wrapped) + "\n" if wrapped else "")


def render_report(report: Report, fmt: str) -> tuple[str, str]:
    """``(output, notes for standard error)`` of ``report`` in ``fmt`` (see the module docstring)."""
    if fmt not in FORMATS:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    notes = "".join(f"{line}\n" for line in report.notes)
    if fmt == "json":
        return json.dumps(json_safe(report.records), indent=2, ensure_ascii=False, allow_nan=False) + "\n", notes
    if fmt == "csv":
        return render(flatten_records(report.records) if report.csv_frame is None else report.csv_frame, fmt), notes
    if fmt == "latex":
        return render(report.frame, fmt, report.title), notes
    if fmt == "html":
        return render_html(report), ""
    if fmt == "markdown":  # one paragraph per note
        return _markdown(report.frame, report.title, report.hover) + "".join(f"\n{line}\n" for line in report.notes), ""
    return _terminal_report(report, terminal_width()), ""
