"""``taskexp site``: every learning table, claims table and figure of the given databases on one HTML page."""

from __future__ import annotations

from pathlib import Path

import typer

from taskexp.cli.common import DB_HELP
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list
DbsOption = typer.Option(..., "--db", show_default=False,
                         help=DB_HELP + " Repeat it: --db a.sqlite --db b.sqlite (one section each).")


@app.callback(invoke_without_command=True)
def site(
    db: list[str] = DbsOption,
    out: str = typer.Option(..., "--out", help="Folder to write index.html into (created if missing)."),
    figures: str | None = typer.Option("results", help=(
        "Folder of the committed figures to embed (those of each database: taskexp/reporting/site.py FIGURES); "
        "'' for none."
        )),
    eval_mode: str = typer.Option("stochastic", "--eval", help="stochastic or deterministic evaluation."),
) -> None:
    """Write DIR/index.html: one self-contained page (no external references) with the learning tables and their
    verdicts (hover for the numbers, click a cell for its runs), the claims and the figures. Read-only on the
    databases."""
    from taskexp.reporting.site import write_site

    if eval_mode not in ("stochastic", "deterministic"):
        raise TaskexpError(f"--eval must be stochastic or deterministic, got {eval_mode!r}")
    path = write_site(list(db), Path(out), Path(figures) if figures else None, eval_mode)
    typer.echo(f"{path} ({path.stat().st_size / 1e6:.2f} MB)")
