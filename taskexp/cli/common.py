"""Options and helpers shared by the CLI commands."""

from __future__ import annotations

import typer

from taskexp.errors import TaskexpError

DB_HELP = "Results database: a path or an SQLAlchemy URL (default: $TASKEXP_DB, else results/taskexp.sqlite)."

DbOption = typer.Option(None, "--db", help=DB_HELP, show_default=False)


def require_positive(name: str, value: float) -> None:
    if value <= 0:
        raise TaskexpError(f"{name} must be positive, got {value:g}")
