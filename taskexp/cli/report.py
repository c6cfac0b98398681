"""``taskexp report``: render stored results as tables in the thesis' format."""

from __future__ import annotations

from typing import Optional

import typer

from taskexp.cli.common import DbOption
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list

TABLES = ("entropy", "success", "performance", "action-norm")


@app.callback(invoke_without_command=True)
def report(
    table: str = typer.Option("entropy", help=f"Which table: {', '.join(TABLES)}."),
    env: Optional[str] = typer.Option(None, help="Environment (required for learning tables; filters the entropy table).", show_default=False),
    fmt: str = typer.Option("terminal", "--format", help="terminal, markdown, latex or csv."),
    compare: Optional[str] = typer.Option(None, help="'thesis': show the thesis' value beside each of ours (learning tables).", show_default=False),
    eval_mode: str = typer.Option("stochastic", "--eval", help="Learning tables: stochastic (actions sampled, as the thesis' action norms indicate) or deterministic (mean action)."),
    db: Optional[str] = DbOption,
    out: Optional[str] = typer.Option(None, help="Write to this file instead of standard output.", show_default=False),
) -> None:
    """Render stored measurements or learning runs from the results database."""
    from taskexp.reporting.render import FORMATS, render
    from taskexp.storage import Database

    if fmt not in FORMATS:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    if table not in TABLES:
        raise TaskexpError(f"unknown table {table!r}; choose one of: {', '.join(TABLES)}")
    if compare not in (None, "thesis"):
        raise TaskexpError(f"--compare takes 'thesis', got {compare!r}")
    if eval_mode not in ("stochastic", "deterministic"):
        raise TaskexpError(f"--eval must be stochastic or deterministic, got {eval_mode!r}")
    database = Database(db, create=False)
    if table == "entropy":
        from taskexp.reporting.entropy_table import entropy_frame, stored_entropy_records

        records = stored_entropy_records(database, env)
        if not records:
            raise TaskexpError(f"no entropy measurements stored in {database.url}; run `taskexp entropy` first")
        text = render(entropy_frame(records, fmt), fmt, title="Task-space entropy (nats)")
    else:
        from taskexp.envs import get_env_spec
        from taskexp.reporting.learning_tables import learning_table, run_metrics, table_title

        if env is None:
            raise TaskexpError(f"--env is required for the {table} table")
        get_env_spec(env)
        frame = learning_table(run_metrics(database, env, eval_mode), table, env, compare=compare == "thesis")
        text = render(frame, fmt, title=table_title(table, env, eval_mode))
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
