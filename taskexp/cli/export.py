"""``taskexp export``: the runs, metrics and curves of a database as tidy tables (CSV or Parquet)."""

from __future__ import annotations

from pathlib import Path

import typer

from taskexp.cli.common import DbOption

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def export(
    out: str = typer.Option(..., "--out", help="Folder to write runs, metrics and curves into (created if missing)."),
    format: str = typer.Option("csv", "--format", help="csv, or parquet (needs pyarrow)."),
    db: str | None = DbOption,
) -> None:
    """Write runs (one row per finished training job), metrics and curves (long format) for pandas.

    Read-only on the database. See docs/runs-and-sweeps.md for the columns.
    """
    from taskexp.reporting.export import check_format
    from taskexp.reporting.export import export as write
    from taskexp.storage import Database

    check_format(format)  # before anything is opened or written
    database = Database(db, create=False)
    for name, (path, rows) in write(database, format, Path(out)).items():
        typer.echo(f"{name:>8}: {rows:,} rows in {path}")
