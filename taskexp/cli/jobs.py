"""``taskexp jobs``: list stored jobs by status, or the errors of failed ones."""

from __future__ import annotations

from typing import Optional

import typer

from taskexp.cli.common import DbOption

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def jobs(
    failed: bool = typer.Option(False, "--failed", help="Show failed jobs with their errors."),
    kind: Optional[str] = typer.Option(None, help="Only jobs of this kind (entropy, train).", show_default=False),
    db: Optional[str] = DbOption,
) -> None:
    """Count jobs by kind and status; ``--failed`` lists the failures."""
    from collections import Counter

    from taskexp.storage import Database

    database = Database(db, create=False)
    if failed:
        rows = database.jobs(kind=kind, status="failed")
        for job in rows:
            summary = {k: job.config.get(k) for k in ("env", "method", "std", "nsr", "power", "seed", "steps") if k in job.config}
            typer.echo(f"job {job.id} [{job.kind}] {summary}\n    {job.error}")
        typer.echo(f"{len(rows)} failed jobs")
        return
    counts = Counter((job.kind, job.status) for job in database.jobs(kind=kind))
    if not counts:
        typer.echo(f"no jobs in {database.url}")
        return
    from taskexp.reporting.render import render
    import pandas as pd

    statuses = ["done", "running", "pending", "failed"]
    kinds = sorted({k for k, _ in counts})
    frame = pd.DataFrame([{"kind": k, **{s: counts.get((k, s), 0) for s in statuses}} for k in kinds])
    typer.echo(render(frame, "terminal", title=f"jobs in {database.url}"), nl=False)
