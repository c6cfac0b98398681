"""``taskexp sweep``: a grid of learning runs as resumable jobs over worker processes or a Dask cluster."""

from __future__ import annotations

from typing import Any

import typer

from taskexp.cli.common import (
    DbOption,
    EnvOption,
    MethodOptions,
    RunOptions,
    MethodsOption,
    SavePolicyOption,
    StepsOption,
    TensorBoardOption,
    check_policy_store,
    check_tensorboard,
    stderr_console,
    sweep_option_values,
    with_run_options,
)
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
@with_run_options(sweep=True)
def sweep(
    env: str = EnvOption,
    method: str = MethodsOption,
    std: str | None = typer.Option(None, show_default=False, help=(
        "Initial standard deviations (list or range; default 1.0,0.7,0.5,0.3 where the thesis tabulates a Std "
        "grid (the reaching tasks), else 1.0 (the shelf, Table A.12).")),
    seeds: int = typer.Option(25, help="Seeds 0..N-1 per cell (each seed is one trial: goal and start)."),
    method_options: dict[str, Any] = MethodOptions,  # one CLI option per method option (a list each)
    steps: int | None = StepsOption,
    run_options: dict[str, Any] = RunOptions,  # --trainer, --physics, --robot, ...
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
    yes: bool = typer.Option(False, "--yes", help="Accept a grid larger than the safety limit (5,000 runs)."),
    db: str | None = DbOption,
    dry_run: bool = typer.Option(False, "--dry-run", help="Only print how many jobs would run."),
    save_policy: bool = SavePolicyOption,
    tensorboard: str | None = TensorBoardOption,
) -> None:
    """Train every (method, Std, option values, seed) of the grid; finished jobs are kept, the rest run (again).

    Ctrl-C, SIGTERM, a killed worker or a lost Dask scheduler loses no finished job; run the same command to
    resume. Several sweeps may share a database: each job runs once, in the sweep that claims it. The sweep's own
    process is the only writer of the database, also when the jobs run on a cluster.
    """
    from taskexp.cli.ranges import parse_values
    from taskexp.envs import get_env_spec
    from taskexp.jobs.executor_spec import ExecutorSpec
    from taskexp.jobs.grid import MAX_GRID_RUNS, expand_grid
    from taskexp.jobs.sweep import Plan, plan_sweep
    from taskexp.methods import parse_methods
    from taskexp.storage import Database, MissingDatabaseError

    if seeds <= 0 or seeds > MAX_GRID_RUNS:
        raise TaskexpError(f"--seeds must be a count in [1, {MAX_GRID_RUNS:,}], got {seeds}")
    executor_spec = ExecutorSpec(executor, workers, scheduler, connect_timeout)
    tensorboard = check_tensorboard(tensorboard)
    methods = parse_methods(method)
    options = sweep_option_values(method_options, methods)
    steps = get_env_spec(env).steps if steps is None else steps
    if std is None:
        from taskexp.reporting.thesis import thesis_stds

        std = "1.0,0.7,0.5,0.3" if thesis_stds(env) else "1.0"
    configs = expand_grid(env, methods, parse_values(std, field="std"), range(seeds), steps, options,
                          max_runs=None if yes else MAX_GRID_RUNS, **run_options)
    job_configs = [c.to_config() for c in configs]
    if dry_run:  # only reads: creates and changes nothing, not even a missing database
        try:
            plan = plan_sweep(Database(db, create=False), job_configs, record=False)
        except MissingDatabaseError:
            plan = Plan(total=len(configs), done=0, todo=[(-1, config) for config in job_configs])
        typer.echo(f"{len(plan.todo)} jobs to run ({plan.done} of {plan.total} stored)")
        return
    runner = executor_spec.build(tensorboard)  # before opening the database: an unreachable scheduler creates nothing
    try:
        database = Database(db)
        check_policy_store(database, save_policy)
        plan = plan_sweep(database, job_configs)
        if not plan.todo:
            typer.echo(f"0 jobs to run: all {plan.total} are stored in {database.url}")
            runner.shutdown()
            return
    except BaseException:
        runner.shutdown(kill=True)
        raise
    address = getattr(runner, "address", None)
    if address:
        typer.echo(f"Dask scheduler {address}: {runner.capacity} worker thread(s)", err=True)
    status = _run_with_display(database, plan, runner, steps, save_policy)
    elsewhere = f"; {status.elsewhere} of them by another process" if status.elsewhere else ""
    typer.echo(f"sweep finished: {status.done} of {status.total} done, {status.failed} failed{elsewhere} "
               f"({status.steps_per_second:,.0f} env steps/s)")
    if status.failed:
        typer.echo("failed jobs: `taskexp jobs --failed` shows their errors; run the sweep again to retry", err=True)
        raise typer.Exit(1)


def _run_with_display(database, plan, executor, steps_per_job: int, save_policy: bool = True):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from taskexp.jobs.sweep import run_sweep

    columns = (TextColumn("jobs"), BarColumn(), MofNCompleteColumn(),
               TextColumn("running {task.fields[running]} · waiting {task.fields[waiting]} · "
                          "failed {task.fields[failed]} · {task.fields[rate]} steps/s"),
               TimeRemainingColumn())
    with Progress(*columns, console=stderr_console()) as progress:
        task = progress.add_task("sweep", total=plan.total, completed=plan.done, running=0, waiting=0, failed=0,
                                 rate="–")

        def update(status) -> None:
            # Progress in job units, refined by the steps of running jobs for a smooth ETA.
            partial = min(status.running_steps / steps_per_job, len(status.running))
            progress.update(task, completed=status.done + status.failed + partial, running=len(status.running),
                            waiting=len(status.waiting), failed=status.failed, rate=f"{status.steps_per_second:,.0f}")

        return run_sweep(database, plan, executor, on_update=update, artifacts=save_policy)
