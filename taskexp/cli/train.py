"""``taskexp train``: one learning run of any registered method, stored in the results database."""

from __future__ import annotations

from typing import Any

import typer

from taskexp.cli.common import (
    DbOption,
    EnvOption,
    MethodOption,
    MethodOptions,
    RunOptions,
    SavePolicyOption,
    StepsOption,
    TensorBoardOption,
    check_policy_store,
    check_tensorboard,
    stderr_console,
    with_run_options,
)

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
@with_run_options(sweep=False)
def train(
    env: str = EnvOption,
    method: str = MethodOption,
    std: float = typer.Option(1.0, help="Initial standard deviation σ_old (the thesis' Std)."),
    method_options: dict[str, Any] = MethodOptions,  # one CLI option per method option
    seed: int = typer.Option(0, help="Seed of the trial (goal, initial configuration), network and noise."),
    steps: int | None = StepsOption,
    run_options: dict[str, Any] = RunOptions,  # --trainer, --physics, --robot, ...
    db: str | None = DbOption,
    force: bool = typer.Option(False, "--force", help="Train again even if this run is stored (the old one is kept)."),
    save_policy: bool = SavePolicyOption,
    tensorboard: str | None = TensorBoardOption,
) -> None:
    """Train one agent, evaluate it (stochastic and deterministic) and store everything."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from taskexp.agents.config import RunConfig
    from taskexp.envs import get_env_spec
    from taskexp.jobs.cached import run_cached
    from taskexp.jobs.executor import run_job
    from taskexp.storage import Database

    steps = get_env_spec(env).steps if steps is None else steps
    config = RunConfig(env, method, std, seed, steps, **method_options, **run_options)
    tensorboard = check_tensorboard(tensorboard)
    database = Database(db)
    check_policy_store(database, save_policy)
    with Progress(TextColumn("training"), BarColumn(), TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
                  TimeRemainingColumn(), console=stderr_console(), transient=True) as progress:
        task = progress.add_task("train", total=steps)
        rows, reused = run_cached(database, config.to_config(),
                                  lambda: run_job(config.to_config(), lambda s: progress.update(task, completed=s),
                                                  tensorboard),
                                  seed=seed, force=force, artifacts=save_policy)
    for kind, data in rows:
        if kind == "eval":
            typer.echo(f"{data['mode']:>13}: success={data['success']} return={data['mean_return']:.1f} "
                       f"performance={data['performance']:.1f} rms_action_norm={data['rms_action_norm']:.3f}")
        if kind == "summary":
            typer.echo(f"{'steps':>13}: {data['steps']:,} in {data['wall_s']:.0f} s "
                       f"({data['steps_per_s']:,.0f} steps/s)")
        if kind == "policy" and (save_policy or reused):
            typer.echo(f"{'policy':>13}: {data['bytes']:,} bytes ({data['format']}), sha256 {data['sha256'][:16]}…")
    typer.echo(("reused stored run from " if reused else "stored in ") + database.url, err=True)
