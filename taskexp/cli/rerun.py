"""``taskexp rerun``: train a stored training job again into a scratch database and compare the numbers."""

from __future__ import annotations

import json

import typer

from taskexp.cli.common import DbOption, stderr_console

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def rerun(
    job: int = typer.Option(..., "--job", help="Id of a finished training job (`taskexp jobs`, `taskexp export`)."),
    db: str | None = DbOption,
    into: str | None = typer.Option(
        None, "--into", show_default=False, metavar="PATH",
        help="Database that stores the rerun (kept; default: a temporary one, deleted afterwards). Never the "
             "source database, which is only read."),
    as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
) -> None:
    """Train job --job again from its stored configuration and print stored and new numbers side by side.

    Each final evaluation's performance, success, action norm and mean return, the learning curves and the
    policy's parameters: identical, or how far apart (absolute and relative); then the two machines' provenance
    where it differs. A batched job is rerun alone, which reproduces it where the batch-invariant trainer
    trained it, in whatever group; one stored before depended on its group and that code's rounding
    (docs/runs-and-sweeps.md § "Reruns: where bit-exactness holds").
    """
    import tempfile
    from pathlib import Path

    from taskexp.errors import TaskexpError
    from taskexp.jobs.rerun import rerun_request
    from taskexp.storage import Database

    source = Database(db, create=False)  # read-only: a missing database is an error, never created
    request = rerun_request(source, job)
    if into is not None and source.path is not None and Path(into).expanduser().resolve() == source.path.resolve():
        raise TaskexpError(f"--into {into} is the source database; a rerun never writes there")
    if into is not None:
        target = Database(into)
        _report(request, target, target.url, as_json)
        return
    with tempfile.TemporaryDirectory(prefix="taskexp-rerun-") as scratch:
        _report(request, Database(str(Path(scratch) / "rerun.sqlite")), "a temporary database (deleted)", as_json)


def _report(request, into, where: str, as_json: bool) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from taskexp.jobs.rerun import compare, provenance_differences, provenance_here, provenance_of, rerun

    with Progress(TextColumn("rerun"), BarColumn(), TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
                  TimeRemainingColumn(), console=stderr_console(), transient=True) as progress:
        task = progress.add_task("rerun", total=request.run.steps)
        rows, new_job = rerun(request, into, lambda s: progress.update(task, completed=s))
    comparison = compare(request.rows, rows, request.policy)
    stored_provenance = provenance_of(request.job)
    differences = provenance_differences(stored_provenance, provenance_here(rows))
    group = request.group_size
    if as_json:
        typer.echo(json.dumps({"job": request.job.id, "rerun_job": new_job.id, "into": where,
                               "group_size": group, "rerun_alone": group > 1,
                               "expect_identical": request.expect_identical, **comparison.to_dict(),
                               "provenance": [d.to_dict() for d in differences],
                               "machine_recorded": any(name.startswith("machine.") for name in stored_provenance)}))
        return
    _print_text(request, new_job.id, where, comparison, differences, stored_provenance)


def _print_text(request, new_job: int, where: str, comparison, differences, stored_provenance: dict) -> None:
    run, group = request.run, request.group_size
    typer.echo(f"job {request.job.id}: {run.env_id} {run.method} std {run.std:g} seed {run.seed}, {run.trainer} "
               f"trainer, {run.steps:,} steps; rerun as job {new_job} in {where}")
    if request.batched_before_invariance:
        where = f"in a batched group of {group} runs" if group > 1 else "alone"
        typer.echo(f"note: job {request.job.id} trained {where} before the batched trainer was batch-invariant "
                   "(issue 19): its numbers depended on its group and on that code's rounding, and this rerun "
                   "trains it alone with today's, so it is not expected to be identical")
    elif group > 1:
        typer.echo(f"note: job {request.job.id} trained in a batched group of {group} runs; this rerun trains it "
                   "alone, which gives the same numbers (the batched trainer is batch-invariant, issue 19)")
    typer.echo(f"{'':>13}  {'':<16} {'stored':>14} {'rerun':>14}")
    for mode, rows_of_mode in comparison.evaluations.items():
        for index, difference in enumerate(rows_of_mode):
            typer.echo(f"{mode if index == 0 else '':>13}  {difference.name:<16} {_number(difference.stored):>14} "
                       f"{_number(difference.new):>14}  {difference.verdict()}")
    for difference in comparison.others:
        name, _, detail = difference.name.partition(" (")
        typer.echo(f"{name:>13}: {_verdict(difference, detail.rstrip(')'))}")
    typer.echo("identical: the rerun reproduces every compared number bit for bit" if comparison.identical else
               "differs: see the lines above (absolute Δ and relative to the stored value)")
    if not any(name.startswith("machine.") for name in stored_provenance):
        typer.echo("provenance: the stored job recorded no machine (trained before taskexp recorded one)")
    if differences:
        typer.echo("provenance where the two differ (stored | rerun):")
        for difference in differences:
            typer.echo(f"  {difference.name}: {difference.stored} | {difference.new}")
    else:
        typer.echo("provenance: the same versions, commit and machine")


def _verdict(difference, detail: str) -> str:
    """A curve's (``detail``: ``largest |Δ|``) or the policy's (``parameters sha256``) comparison in words."""
    if detail.startswith("largest"):
        return "identical" if difference.identical else f"largest |Δ| {difference.new:.4g}"
    if difference.identical:
        return f"identical {detail}"
    return f"differs ({detail} {str(difference.stored)[:12]}… | {str(difference.new)[:12]}…)"


def _number(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)
