"""``taskexp evaluate``: evaluate a stored policy again, without training; stored as an ``evaluate`` job."""

from __future__ import annotations

import json

import typer

from taskexp.cli.common import DbOption

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def evaluate(
    job: int = typer.Option(..., "--job", help="Id of a finished training job (`taskexp jobs`, `taskexp export`)."),
    db: str | None = DbOption,
    episodes: int | None = typer.Option(None, help="Evaluation episodes (default: the run's eval_episodes, 10).",
                                        show_default=False),
    mode: str = typer.Option("stochastic", help="stochastic (actions sampled as the policy explores) or "
                                                "deterministic (the mean action)."),
    seed: int | None = typer.Option(None, show_default=False,
                                    help="Evaluation seed (default: the run's, seed + 1,000,003, as the trainer's "
                                         "final evaluation: the stored numbers are reproduced)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    force: bool = typer.Option(False, "--force", help="Evaluate again even if this evaluation is stored."),
) -> None:
    """Evaluate the stored final policy of training job --job and store the result as a job of its own.

    With the defaults it repeats the run's final evaluation of that mode and gives its stored numbers.
    """
    from taskexp.jobs.evaluate import evaluation_request, run_evaluation
    from taskexp.storage import Database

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
