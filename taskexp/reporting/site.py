"""``taskexp site``: every report of the given databases on one self-contained HTML page.

The page (``DIR/index.html``) has no external references: the CSS and a few lines of script are
inline, the figures are embedded as base64 ``data:`` PNGs (downscaled to :data:`MAX_FIGURE_WIDTH`
pixels with Pillow, which comes with matplotlib). For each database with training runs, one section per
environment in it:

* the success, performance and action-norm tables, exactly the :class:`~taskexp.reporting.render.Report`
  objects ``taskexp report --table ... --compare thesis`` builds
  (:func:`~taskexp.reporting.learning_tables.learning_report`; ``--compare thesis`` where the thesis
  tabulates the environment), rendered by
  :func:`~taskexp.reporting.render.render_html`: verdict cells coloured (agree green, differ red,
  undecided amber, not judged grey), the verdict's numbers (difference, margin, p-values) as their
  hover text;
* the thesis' claims about the environment (:func:`~taskexp.reporting.claims.claims_report`, read
  from the database and the databases without training runs, e.g. the entropy database), the
  claim's detail as the verdict's hover text;
* the runs behind every cell: each table cell links to a collapsible list of its runs (job id,
  seed, steps, trainer and the run's success, performance and action norm).

Then the committed figures that belong to the database (:data:`FIGURES`, by the database's file
name; a figure not found under the figures folder is named as missing).
"""

from __future__ import annotations

import base64
import io
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import Cell
from taskexp.reporting.render import Report, html_escape, render_html
from taskexp.storage import Database

#: The committed figures (``results/``, ``results/README.md``) made from each database, by its file name:
#: ``(file, caption)``.
FIGURES: dict[str, list[tuple[str, str]]] = {
    "entropy.sqlite": [
        ("fig4_5_entropy_vs_norm.png", "Fig. 4.5: local entropy vs. RMS action norm, planar arm"),
        ("fig4_6_entropy_vs_power.png", "Fig. 4.6: local entropy vs. Jacobian power, planar arm"),
        ("fig4_7_sample_patterns.png", "Fig. 4.7: sample patterns at one configuration, planar arm"),
        ("fig4_8_entropy_vs_nsr.png", "Fig. 4.8: local and global entropy vs. NSR, planar arm"),
        ("fig4_6_tiago_entropy_vs_power.png", "Fig. 4.6 for the TIAGo arm: entropy vs. Jacobian power"),
    ],
    "planar.sqlite": [
        ("curves_planar_std1.0.png", "Learning curves, planar reaching, Std 1.0 (reduced reproduction)"),
        ("curves_planar_std0.3.png", "Learning curves, planar reaching, Std 0.3 (reduced reproduction)"),
    ],
    "planar_equivalence.sqlite": [
        ("trainers_planar_curves.png", "The batched trainer against the SB3 reference, planar reaching"),
    ],
    "tiago_shelf.sqlite": [
        ("fig5_4_shelf_curves.png", "Fig. 5.4: learning curves of PPO, RRL and TSB on the shelf"),
        ("fig5_8_bias_inits.png", "Fig. 5.8: TSB's three bias initialisations (full, first 300 k steps)"),
        ("fig5_5_6_bias_seed0.png", "Figs. 5.5, 5.6: the learned bias of TSB seed 0"),
        ("fig5_7_bias_init.png", "Fig. 5.7: the initial bias distributions in the scene"),
    ],
    "tiago_shelf_v1.sqlite": [
        ("fig5_4_shelf_v1_curves.png", "Fig. 5.4 on the v1 shelf: learning curves of PPO, RRL and TSB"),
        ("fig5_5_6_bias_seed0_v1.png", "Figs. 5.5, 5.6 on the v1 shelf: the learned bias of TSB seed 0"),
        ("fig5_7_bias_init_v1.png", "Fig. 5.7 on the v1 shelf: the initial bias distributions"),
    ],
}
MAX_FIGURE_WIDTH = 1000
"""Embedded figures wider than this (pixels) are downscaled to it."""
TABLES = ("success", "performance", "action-norm")
RUN_METRICS = (("success", "success"), ("performance", "performance"), ("rms_action_norm", "action norm"))

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1400px; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 2px solid #ccc; margin-top: 2em; } h3 { margin-top: 1.5em; }
table.report { border-collapse: collapse; margin: 1em 0 0.3em; font-size: 0.85em; }
table.report caption { text-align: left; font-weight: bold; padding: 0.3em 0; }
table.report th, table.report td { border: 1px solid #bbb; padding: 0.25em 0.45em; vertical-align: top; }
table.report th { background: #eee; }
table.report td a { color: inherit; text-decoration: none; border-bottom: 1px dotted #666; }
td.verdict { cursor: help; }
.verdict-agree { background: #c8ecc8; } .verdict-differ { background: #f6c3c3; }
.verdict-undecided { background: #fde3a7; } .verdict-not-judged { background: #e3e3e3; color: #555; }
p.note { font-size: 0.8em; color: #555; margin: 0.2em 0; max-width: 1100px; }
.legend span { padding: 0.1em 0.5em; margin-right: 0.5em; border: 1px solid #bbb; }
details { margin: 0.2em 0; font-size: 0.85em; } details:target, details[open] { background: #f7f7fb; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; } nav a { margin-right: 1em; }
"""
SCRIPT = """
function openTarget() {
  var id = decodeURIComponent(location.hash.slice(1));
  var el = id && document.getElementById(id);
  if (el && el.tagName === "DETAILS") { el.open = true; el.scrollIntoView(); }
}
window.addEventListener("hashchange", openTarget); window.addEventListener("load", openTarget);
"""


def slug(text: str) -> str:
    """``text`` as an HTML id fragment (letters, digits, ``-``)."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "x"


def training_envs(db: Database) -> list[str]:
    """The environments (env ids, :func:`~taskexp.reporting.runs.run_env`) of the finished training runs in ``db``."""
    from taskexp.reporting.runs import run_env

    return sorted({env for job, _ in db.latest_results("train", "eval") if (env := run_env(job.config)) is not None})


def _runs_html(selection, anchors: dict[Cell, str]) -> str:
    """A collapsible list of every cell's runs: job id, seed, steps, trainer, the run's metrics."""
    runs = selection.runs
    out = ["<h4>Runs behind the cells</h4>"]
    for cell, anchor in anchors.items():
        rows = runs[[c == cell for c in runs["cell"]]].sort_values("seed")
        body = []
        for _, run in rows.iterrows():
            metrics = "".join(f"<td>{html_escape(_number(run[key]))}</td>" for key, _ in RUN_METRICS)
            body.append(f"<tr><td>{int(run['job_id'])}</td><td>{html_escape(run['seed'])}</td>"
                        f"<td>{html_escape(run['steps'])}</td><td>{html_escape(run['trainer'])}</td>{metrics}"
                        f"<td>{html_escape(Path(str(run['database'])).name)}</td></tr>")
        header = "".join(f"<th>{name}</th>" for name in ("job id", "seed", "steps", "trainer",
                                                         *(label for _, label in RUN_METRICS), "database"))
        out.append(f'<details id="{anchor}"><summary>{html_escape(cell.label)}: {len(rows)} runs</summary>'
                   f'<table class="report runs"><thead><tr>{header}</tr></thead><tbody>{"".join(body)}</tbody>'
                   "</table></details>")
    return "\n".join(out) + "\n"


def _number(value) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "–"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    return f"{float(value):.4g}"


def _links(report: Report, anchors: dict[Cell, str]) -> pd.DataFrame | None:
    if report.cells is None:
        return None
    return report.cells.apply(lambda column: column.map(lambda cell: f"#{anchors[cell]}" if cell in anchors else ""))


def _claims(env: str, databases: list[Database], mode: str) -> Report | None:
    """The claims report of ``env`` with each verdict's detail as its hover text; ``None`` where the thesis has none."""
    from taskexp.reporting.claims import claim_tasks, claims_report
    from taskexp.reporting.thesis import thesis_task

    if thesis_task(env) not in claim_tasks():
        return None
    report = claims_report(env, databases, mode)
    columns = list(report.frame.columns)
    empty = {c: "" for c in columns}
    hover = pd.DataFrame([{**empty, "verdict": r["detail"]} for r in report.records], columns=columns)
    verdicts = pd.DataFrame([{**empty, "verdict": r["verdict"]} for r in report.records], columns=columns)
    return replace(report, hover=hover, verdicts=verdicts)


def env_section(db: Database, name: str, env: str, others: list[Database], mode: str = "stochastic") -> tuple[str, str]:
    """``(id, html)`` of one environment's reports from ``db`` (``others``: databases for the claims besides ``db``)."""
    from taskexp.reporting.learning_tables import THESIS_METRIC, learning_report
    from taskexp.reporting.runs import load_selection
    from taskexp.reporting.thesis import thesis_cells

    section_id = slug(f"{Path(name).stem}-{env}")
    selection = load_selection(db, env, mode)
    anchors = {cell: f"runs-{section_id}-{k}" for k, cell in enumerate(selection.cells)}
    out = [f'<h3 id="{section_id}">{html_escape(env)} <small>({html_escape(Path(name).name)})</small></h3>']
    for table in TABLES:
        compare = bool(thesis_cells(env, THESIS_METRIC[table]))
        report = learning_report(selection, table, env, mode, compare=compare)
        out.append(render_html(report, _links(report, anchors), table_id=f"{section_id}-{table}"))
    try:
        claims = _claims(env, [db, *others], mode)
    except TaskexpError as exc:
        out.append(f'<p class="note">claims not checked: {html_escape(exc)}</p>')
    else:
        if claims is not None:
            out.append(render_html(claims, table_id=f"{section_id}-claims"))
    out.append(_runs_html(selection, anchors))
    return section_id, "\n".join(out)


def embed_png(path: Path, max_width: int = MAX_FIGURE_WIDTH) -> str:
    """``path`` as a ``data:image/png;base64,...`` URI, downscaled to ``max_width`` pixels."""
    from PIL import Image

    data = path.read_bytes()
    with Image.open(io.BytesIO(data)) as image:
        if image.width > max_width:
            resized = image.convert("RGB").resize((max_width, round(image.height * max_width / image.width)),
                                                  Image.Resampling.LANCZOS)
            buffer = io.BytesIO()
            resized.save(buffer, format="PNG", optimize=True)
            data = buffer.getvalue()
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def figures_html(name: str, folder: Path) -> str:
    """The figures of the database file ``name`` (:data:`FIGURES`) found in ``folder``, embedded."""
    out = []
    for file, caption in FIGURES.get(Path(name).name, []):
        path = folder / file
        if not path.is_file():
            out.append(f'<p class="note">figure {html_escape(file)} ({html_escape(caption)}) not found in '
                       f"{html_escape(folder)}</p>")
            continue
        out.append(f'<figure id="fig-{slug(file)}"><img alt="{html_escape(caption)}" src="{embed_png(path)}">'
                   f"<figcaption>{html_escape(caption)} (<code>{html_escape(file)}</code>)</figcaption></figure>")
    return "\n".join(out)


def build_site(locations: list[str], figures: Path | None = None, mode: str = "stochastic") -> str:
    """The page of the databases at ``locations`` (opened read-only); figures read from ``figures``."""
    if not locations:
        raise TaskexpError("give at least one --db")
    databases = [Database(location, create=False) for location in locations]
    envs = [training_envs(db) for db in databases]
    without_runs = [db for db, found in zip(databases, envs, strict=True) if not found]
    sections: list[str] = []
    contents: list[tuple[str, str, list[tuple[str, str]]]] = []
    for location, db, found in zip(locations, databases, envs, strict=True):
        name = Path(location.removeprefix("sqlite:///")).name
        sections.append(f'<h2 id="{slug(name)}">{html_escape(name)}</h2>')
        contents.append((slug(name), name, []))
        if not found:
            sections.append('<p class="note">no training runs: measurements and figures only.</p>')
        for env in found:
            section_id, html = env_section(db, name, env, [d for d in without_runs if d is not db], mode)
            sections.append(html)
            contents[-1][2].append((section_id, env))
        if figures is not None:
            sections.append(figures_html(name, figures))
    toc = "".join(f'<li><a href="#{i}">{html_escape(n)}</a>'
                  + ("<ul>" + "".join(f'<li><a href="#{e_id}">{html_escape(e)}</a></li>' for e_id, e in subs)
                     + "</ul>" if subs else "") + "</li>" for i, n, subs in contents)
    legend = ('<p class="legend">Verdicts: <span class="verdict-agree">✓ agrees / confirmed</span>'
              '<span class="verdict-differ">✗ differs / refuted</span><span class="verdict-undecided">? undecided'
              '</span><span class="verdict-not-judged">· not judged / not enough data</span> — hover a verdict cell '
              "for its numbers; click a cell for its runs.</p>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>taskexp results</title>"
            f"<style>{CSS}</style><script>{SCRIPT}</script></head><body>\n"
            "<h1>taskexp: results against the thesis</h1>\n"
            f"<p>Made by <code>taskexp site</code> from {len(databases)} "
            f"database{'s' if len(databases) != 1 else ''} ({html_escape(mode)} evaluation).</p>\n"
            f"{legend}\n<nav><ul>{toc}</ul></nav>\n" + "\n".join(sections) + "\n</body></html>\n")


def write_site(locations: list[str], out: Path, figures: Path | None = None, mode: str = "stochastic") -> Path:
    """Write ``out/index.html`` (:func:`build_site`); returns its path."""
    page = build_site(locations, figures, mode)
    try:
        out.mkdir(parents=True, exist_ok=True)
        path = out / "index.html"
        temporary = out / ".index.html.tmp"
        temporary.write_text(page, encoding="utf-8")
        temporary.replace(path)
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}/index.html: {exc.strerror}") from None
    return path
