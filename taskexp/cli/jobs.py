"""``taskexp jobs``: list stored jobs by status, or the errors of failed ones."""

from __future__ import annotations

import typer

from taskexp.cli.common import DbOption
from taskexp.errors import ConfigError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list

SUMMARY_FIELDS = ("env", "method", "std", "nsr", "power", "seed", "steps")


#: Job kinds a user can list (``call`` jobs run a named function: tests and extensions).
JOB_KINDS = ("entropy", "train", "evaluate", "action_norms", "call")


@app.callback(invoke_without_command=True)
def jobs(
    failed: bool = typer.Option(False, "--failed", help="Show failed jobs with their errors."),
    kind: str | None = typer.Option(None, help="Only jobs of this kind: entropy, train or evaluate (call: jobs that "
                                               "run a named function).", show_default=False),
    db: str | None = DbOption,
) -> None:
    """Count jobs by kind and status; --failed lists the failures with their errors.

    "stale" counts running jobs whose process is gone (or whose lease expired):
    the next sweep, train or entropy of the same configuration reclaims and runs them.
    """
    from collections import Counter

    from taskexp.storage import Database

    if kind is not None and kind not in JOB_KINDS:
        raise ConfigError("kind", f"must be one of {', '.join(JOB_KINDS)}, got {kind!r}")
    database = Database(db, create=False)
    if failed:
        rows = database.jobs(kind=kind, status="failed")
        for job in rows:
            summary = {k: job.config.get(k) for k in SUMMARY_FIELDS if k in job.config}
            typer.echo(f"job {job.id} [{job.kind}] {summary}\n    {job.error}")
        typer.echo(f"{len(rows)} failed jobs")
        return
    counts = Counter((job.kind, "stale" if database.is_stale(job) else job.status) for job in database.jobs(kind=kind))
    if not counts:
        typer.echo(f"no jobs in {database.url}")
        return
    import pandas as pd

    from taskexp.reporting.render import render

    statuses = ["done", "running", "stale", "pending", "failed"]
    kinds = sorted({k for k, _ in counts})
    frame = pd.DataFrame([{"kind": k, **{s: counts.get((k, s), 0) for s in statuses}} for k in kinds])
    typer.echo(render(frame, "terminal", title=f"jobs in {database.url}"), nl=False)
