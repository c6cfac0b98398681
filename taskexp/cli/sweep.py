"""``taskexp sweep``: a grid of learning runs as resumable jobs over worker processes or a Dask cluster."""

from __future__ import annotations

import typer

from taskexp.cli.common import DbOption, EnvOption, MethodOption, PowerOption, StepsOption, stderr_console
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def sweep(
    env: str = EnvOption,
    method: str = MethodOption,
    nsr: str = typer.Option("0,50,90,99.9,100", help="Null Space Reductions in percent (list or range)."),
    std: str = typer.Option("1.0,0.7,0.5,0.3", help="Initial standard deviations (list or range)."),
    seeds: int = typer.Option(25, help="Seeds 0..N-1 per cell (each seed is one trial: goal and start)."),
    power: float = PowerOption,
    steps: int = StepsOption,
    workers: int | None = typer.Option(
        None, show_default=False,
        help="Worker processes on this machine, one torch thread each (default 2); with --executor processes, "
             "0 runs the jobs in this process."),
    executor: str = typer.Option(
        "processes", help="processes (a pool of local worker processes) or dask (a Dask cluster: the one at "
                          "--scheduler, else a local cluster of --workers single-threaded processes)."),
    scheduler: str | None = typer.Option(
        None, show_default=False, metavar="ADDRESS",
        help="Address of a running Dask scheduler, e.g. tcp://HOST:8786 (needs --executor dask; its workers "
             "must have this taskexp version installed). See docs/cluster.md."),
    connect_timeout: float = typer.Option(10.0, help="Seconds to reach the --scheduler before giving up."),
    db: str | None = DbOption,
    dry_run: bool = typer.Option(False, "--dry-run", help="Only print how many jobs would run."),
) -> None:
    """Train every (Std, NSR, seed) of the grid; finished jobs are kept, the rest run (again).

    Ctrl-C, a killed worker or a lost Dask scheduler loses no finished job; run the same command to resume.
    This process is the only writer of the database, also when the jobs run on a cluster.
    """
    from taskexp.cli.ranges import parse_values
    from taskexp.jobs.executor_spec import ExecutorSpec
    from taskexp.jobs.sweep import expand_grid, plan_sweep
    from taskexp.storage import Database

    if seeds <= 0:
        raise TaskexpError(f"--seeds must be a positive count, got {seeds}")
    executor_spec = ExecutorSpec(executor, workers, scheduler, connect_timeout)
    configs = expand_grid(env, method, parse_values(std), parse_values(nsr), range(seeds), steps, power)
    database = Database(db)
    job_configs = [c.to_config() for c in configs]
    plan = plan_sweep(database, job_configs, record=False)
    if dry_run:
        typer.echo(f"{len(plan.todo)} jobs to run ({plan.done} of {plan.total} stored)")
        return
    if not plan.todo:
        typer.echo(f"0 jobs to run: all {plan.total} are stored in {database.url}")
        return
    runner = executor_spec.build()  # before recording the jobs: an unreachable scheduler changes nothing
    try:
        plan = plan_sweep(database, job_configs)
    except BaseException:
        runner.shutdown(kill=True)
        raise
    address = getattr(runner, "address", None)
    if address:
        typer.echo(f"Dask scheduler {address}: {runner.capacity} worker thread(s)", err=True)
    status = _run_with_display(database, plan, runner, steps)
    typer.echo(f"sweep finished: {status.done} of {status.total} done, {status.failed} failed "
               f"({status.steps_per_second:,.0f} env steps/s)")
    if status.failed:
        typer.echo("failed jobs: `taskexp jobs --failed` shows their errors; run the sweep again to retry", err=True)
        raise typer.Exit(1)


def _run_with_display(database, plan, executor, steps_per_job: int):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from taskexp.jobs.sweep import run_sweep

    columns = (TextColumn("jobs"), BarColumn(), MofNCompleteColumn(),
               TextColumn("running {task.fields[running]} · failed {task.fields[failed]} · "
                          "{task.fields[rate]} steps/s"),
               TimeRemainingColumn())
    with Progress(*columns, console=stderr_console()) as progress:
        task = progress.add_task("sweep", total=plan.total, completed=plan.done, running=0, failed=0, rate="–")  # noqa: RUF001

        def update(status) -> None:
            # Progress in job units, refined by the steps of running jobs for a smooth ETA.
            partial = min(status.running_steps / steps_per_job, len(status.running))
            progress.update(task, completed=status.done + status.failed + partial, running=len(status.running),
                            failed=status.failed, rate=f"{status.steps_per_second:,.0f}")

        return run_sweep(database, plan, executor, on_update=update)
