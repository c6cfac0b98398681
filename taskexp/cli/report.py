"""``taskexp report``: render stored results as tables in the thesis' format."""

from __future__ import annotations

from typing import Optional

import typer

from taskexp.cli.common import DbOption
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False)

TABLES = ("entropy",)


@app.callback(invoke_without_command=True)
def report(
    table: str = typer.Option("entropy", help=f"Which table: {', '.join(TABLES)}."),
    env: Optional[str] = typer.Option(None, help="Only rows of this environment.", show_default=False),
    fmt: str = typer.Option("terminal", "--format", help="terminal, markdown, latex or csv."),
    db: Optional[str] = DbOption,
    out: Optional[str] = typer.Option(None, help="Write to this file instead of standard output.", show_default=False),
) -> None:
    """Render stored measurements from the results database."""
    from taskexp.reporting.entropy_table import entropy_frame, stored_entropy_records
    from taskexp.reporting.render import FORMATS, render
    from taskexp.storage import Database

    if fmt not in FORMATS:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    if table not in TABLES:
        raise TaskexpError(f"unknown table {table!r}; choose one of: {', '.join(TABLES)}")
    database = Database(db, create=False)
    records = stored_entropy_records(database, env)
    if not records:
        raise TaskexpError(f"no entropy measurements stored in {database.url}; run `taskexp entropy` first")
    text = render(entropy_frame(records, fmt), fmt, title="Task-space entropy (nats)")
    _write(text, out)


def _write(text: str, out: str | None) -> None:
    if out is None:
        typer.echo(text, nl=False)
        return
    try:
        with open(out, "w") as handle:
            handle.write(text)
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}: {exc.strerror}") from None
