"""``taskexp evaluate``: evaluate a stored policy again, without training; stored as an ``evaluate`` job."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import typer

from taskexp.cli.common import DbOption
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def evaluate(
    job: int | None = typer.Option(None, "--job", show_default=False,
                                   help="Id of a finished training job (`taskexp jobs`, `taskexp export`)."),
    env: str | None = typer.Option(None, show_default=False,
                                   help="With --action-norms instead of --job: every finished training run of this "
                                        "environment that has a stored policy."),
    action_norms: bool = typer.Option(False, "--action-norms", help=(
        "Measure every candidate definition of the thesis' action norm in one pass (stochastic and deterministic, "
        "clipped and unclipped; docs/action_norm.md); stored as an action_norms job per training run.")),
    db: str | None = DbOption,
    episodes: int | None = typer.Option(None, help="Evaluation episodes (default: the run's eval_episodes, 10).",
                                        show_default=False),
    mode: str = typer.Option("stochastic", help="stochastic (actions sampled as the policy explores) or "
                                                "deterministic (the mean action)."),
    seed: int | None = typer.Option(None, show_default=False,
                                    help="Evaluation seed (default: the run's, seed + 1,000,003, as the trainer's "
                                         "final evaluation: the stored numbers are reproduced)."),
    shard: str | None = typer.Option(None, show_default=False, help=(
        "With --action-norms --env: only every N-th run from the K-th (K/N, K from 0), so that N processes "
        "share the runs (e.g. 0/2 and 1/2 on two cores).")),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    force: bool = typer.Option(False, "--force", help="Evaluate again even if this evaluation is stored."),
) -> None:
    """Evaluate the stored final policy of training job --job and store the result as a job of its own.

    With the defaults it repeats the run's final evaluation of that mode and gives its stored numbers.
    """
    from taskexp.jobs.evaluate import evaluation_request, run_evaluation
    from taskexp.storage import Database

    if action_norms:
        _action_norms(db, job, env, episodes, mode, seed, as_json, force, shard)
        return
    if shard is not None:
        raise TaskexpError("--shard applies to --action-norms --env only")
    if env is not None:
        raise TaskexpError("--env selects runs only with --action-norms; give --job ID")
    if job is None:
        raise TaskexpError("give --job ID (or --action-norms with --job ID or --env ENV)")
    database = Database(db, create=False, readonly=False)  # a missing database is an error, not created
    request = evaluation_request(database, job, episodes, mode, seed)
    rows, reused = run_evaluation(database, request, force=force)
    result = next(data for kind, data in rows if kind == "eval")
    if as_json:
        typer.echo(json.dumps({"job": job, "seed": request.seed, "reused": reused, **result}))
    else:
        typer.echo(f"job {job} {result['mode']:>13}: success={result['success']} return={result['mean_return']:.1f} "
                   f"performance={result['performance']:.1f} rms_action_norm={result['rms_action_norm']:.3f} "
                   f"({result['episodes']} episodes, seed {request.seed})")
    typer.echo(("reused stored evaluation from " if reused else "stored in ") + database.url, err=True)


def _shard(text: str) -> tuple[int, int]:
    """``K/N`` as ``(K, N)`` with ``0 ≤ K < N``; a one-line error otherwise."""
    parts = text.split("/")
    if len(parts) == 2 and all(part.strip().isdigit() for part in parts):
        index, count = int(parts[0]), int(parts[1])
        if 0 <= index < count:
            return index, count
    raise TaskexpError(f"--shard must be K/N with 0 <= K < N (e.g. 0/2), got {text!r}")


def _action_norms(db: str | None, job: int | None, env: str | None, episodes: int | None, mode: str,
                  seed: int | None, as_json: bool, force: bool, shard: str | None = None) -> None:
    """``--action-norms``: every candidate norm of one run (--job) or of every run of --env with a policy.

    :param db: the database; :param job: a training job's id; :param env: all runs of this environment.
    :param episodes: evaluation episodes; :param mode: must stay the default (both modes are measured).
    :param seed: evaluation seed; :param as_json: one JSON object per run; :param force: measure again.
    :param shard: ``K/N``: only the runs at positions K, K + N, ... of --env's (N processes share them).
    """
    from taskexp.agents.action_norms import CANDIDATES
    from taskexp.jobs.evaluate import action_norms_request, run_action_norms
    from taskexp.storage import Database

    if mode != "stochastic":
        raise TaskexpError("--action-norms measures both modes; leave out --mode")
    if (job is None) == (env is None):
        raise TaskexpError("--action-norms needs exactly one of --job ID and --env ENV")
    database = Database(db, create=False, readonly=False)
    ids = _selected_jobs(database, job, env, shard)
    requests = [action_norms_request(database, job_id, episodes, seed) for job_id in ids]  # all checked first
    reused_count = 0
    with _progress(len(ids) if job is None and not as_json else 0) as report:
        for position, (job_id, request) in enumerate(zip(ids, requests, strict=True)):
            rows, reused = run_action_norms(database, request, force=force)
            reused_count += reused
            row = next(data for kind, data in rows if kind == "action_norms")
            if as_json:
                typer.echo(json.dumps({"job": job_id, "seed": request.seed, "reused": reused, **row}))
            elif job is not None:
                for name in CANDIDATES:
                    value = row.get(name)
                    typer.echo(f"{name:36} {'–' if value is None else f'{value:.4f}'}")
            else:
                report(position + 1, reused_count,
                       f"[{position + 1}/{len(ids)}] job {job_id}: stochastic_clipped_rms="
                       f"{row['stochastic_clipped_rms']:.3f} deterministic_clipped_rms="
                       f"{row['deterministic_clipped_rms']:.3f}" + (" (reused)" if reused else ""))
    typer.echo(f"{len(ids)} action_norms evaluations ({reused_count} reused) in {database.url}", err=True)


@contextmanager
def _progress(total: int) -> Iterator[Callable[[int, int, str], None]]:
    """Progress of ``--action-norms --env`` on stderr: ``report(done, reused, line)`` after each run.

    On a terminal a progress bar like ``taskexp sweep``'s; otherwise (a log file, a pipe) ``line`` of the first run
    and of each run that completes another 10 % of the ``total`` (every run when there are at most ten), so that
    logs stay readable. ``total`` 0: nothing is shown.
    """
    from taskexp.cli.common import stderr_console

    console = stderr_console()
    if total and console.is_terminal:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        columns = (TextColumn("action norms"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("reused {task.fields[reused]}"), TimeRemainingColumn())
        with Progress(*columns, console=console) as progress:
            task = progress.add_task("action norms", total=total, reused=0)
            yield lambda done, reused, _line: progress.update(task, completed=done, reused=reused)
        return

    def sparse(done: int, _reused: int, line: str) -> None:
        if total and (done == 1 or done * 10 // total > (done - 1) * 10 // total):
            typer.echo(line, err=True)

    yield sparse


def _selected_jobs(database, job: int | None, env: str | None, shard: str | None) -> list[int]:
    """The training job ids ``--action-norms`` measures: ``[job]``, or the runs of ``env`` with a policy (this shard).

    :param database: the open database; :param job: one job's id; :param env: all runs of this environment;
    :param shard: ``K/N`` or ``None``.
    """
    from taskexp.jobs.evaluate import jobs_with_policies

    if shard is not None and job is not None:
        raise TaskexpError("--shard applies to --action-norms --env only")
    index, count = _shard(shard) if shard is not None else (0, 1)
    if job is not None:
        return [job]
    from taskexp.envs import get_env_spec

    assert env is not None
    get_env_spec(env.split("[")[0])
    ids, without = jobs_with_policies(database, env)
    if not ids:
        raise TaskexpError(f"no finished training run of {env} with a stored policy in {database.url}"
                           + (f" ({without} without one)" if without else ""))
    if without:
        typer.echo(f"{without} finished runs of {env} have no stored policy: skipped", err=True)
    return ids[index::count]
