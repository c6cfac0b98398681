"""``taskexp report``: render stored results as tables in the thesis' format, or check the thesis' claims."""

from __future__ import annotations

import typer

from taskexp.cli.common import DB_HELP, EeLinkOption, RobotOption, open_databases
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list

TABLES = ("entropy", "success", "performance", "action-norm", "action-norms", "improvement", "claims", "trainers",
          "physics")
MULTI_DB_TABLES = ("claims", "trainers", "physics")
DbsOption = typer.Option(None, "--db", show_default=False,
                         help=DB_HELP + " --table claims, trainers and physics read several: "
                         "--db a.sqlite --db b.sqlite.")


@app.callback(invoke_without_command=True)
def report(
    table: str = typer.Option("entropy", help=(
        f"Which report: {', '.join(TABLES)} (trainers: batched against SB3 runs; physics: MuJoCo against PyBullet "
        "runs, per cell with runs of both; action-norms: the thesis' action-norm cells each candidate definition "
        "matches, docs/action_norm.md)."
        )),
    env: str | None = typer.Option(None, help=(
        "Environment (required for learning tables and claims; filters the entropy table)."
        ), show_default=False),
    robot: str | None = RobotOption,
    ee_link: str | None = EeLinkOption,
    fmt: str = typer.Option("terminal", "--format", help=(
        "terminal, markdown, latex, csv, json (one record per cell; fields in docs/reproduction.md) or html "
        "(a fragment; taskexp site writes a whole page)."
        )),
    compare: str | None = typer.Option(None, help=(
        "'thesis': show the thesis' value and a verdict (agree/disagree at α = 0.05) beside each of ours (learning "
        "tables)."
        ), show_default=False),
    eval_mode: str = typer.Option("stochastic", "--eval", help=(
        "Learning tables: stochastic (actions sampled, as the thesis' action norms indicate) or deterministic (mean "
        "action)."
        )),
    stat: str = typer.Option("mean", help=(
        "performance / action-norm cells: mean (95 % t-interval) or iqm (interquartile mean, stratified-bootstrap 95 % "
        "interval)."
        )),
    a: str | None = typer.Option(None, "--a", help=(
        "improvement: the runs X, as method[:option=value,...], e.g. taas:nsr=50."
        ), show_default=False),
    b: str | None = typer.Option(None, "--b", help="improvement: the runs Y, e.g. ppo.", show_default=False),
    metric: str = typer.Option("performance", help=(
        "improvement: the score compared (performance, success or action-norm)."
        )),
    steps: int | None = typer.Option(None, help=(
        "Only runs of this many training steps (where a cell has run groups of several)."
        ), show_default=False),
    power: float | None = typer.Option(None, help=("Only runs of this Jacobian power (methods that have one)."
        ), show_default=False),
    trainer: str | None = typer.Option(None, help="Only runs of this trainer (sb3, batched).", show_default=False),
    paired: bool = typer.Option(False, "--paired", help=(
        "trainers, physics: compare the seeds both sides ran, seed by seed (a seed is one trial: the same goal, "
        "start and initial network on both sides): paired t-test and interval, McNemar's exact test."
        )),
    claims_of: str | None = typer.Option(None, "--claims-of", help=(
        "claims: check the claims the thesis makes about this task (tiago-reach, planar-reach, tiago-shelf) on "
        "--env's runs, e.g. --env reach --robot panda --claims-of tiago-reach: do they carry over to another arm?"
        ), show_default=False),
    db: list[str] | None = DbsOption,
    out: str | None = typer.Option(None, help="Write to this file instead of standard output.", show_default=False),
) -> None:
    """Render stored measurements or learning runs from the results database."""
    from taskexp.reporting.render import render_report

    _check(table, fmt, compare, eval_mode, steps, power)
    if paired and table not in ("trainers", "physics"):
        raise TaskexpError(f"--paired applies to --table trainers and physics, not {table}")
    if claims_of is not None and table != "claims":
        raise TaskexpError(f"--claims-of applies to --table claims, not {table}")
    if db and len(db) > 1 and table not in MULTI_DB_TABLES:
        raise TaskexpError("only --table claims, trainers and physics read several databases; give one --db")
    if env is not None or robot is not None:
        from taskexp.envs import env_id

        env = env_id(env or "", robot, ee_link)  # reach[panda]: the runs and measurements of one arm
    databases = open_databases(db)
    filters = {"steps": steps, "power": power, "trainer": trainer}
    if table == "entropy":
        from taskexp.reporting.entropy_table import entropy_report, stored_entropy_records

        records = stored_entropy_records(databases[0], env)
        if not records:
            raise TaskexpError(f"no entropy measurements stored in {databases[0].url}; run `taskexp entropy` first")
        result = entropy_report(records)
    else:
        from taskexp.envs import get_env_spec

        if env is None:
            raise TaskexpError(f"--env is required for the {table} report")
        get_env_spec(env)
        result = _learning_report(table, env, databases, eval_mode, compare == "thesis", stat, a, b, metric, filters,
                                  paired, claims_of)
    text, notes = render_report(result, fmt)
    _write(text, out)
    if notes:
        typer.echo(notes, nl=False, err=True)


def _check(table: str, fmt: str, compare: str | None, eval_mode: str, steps: int | None, power: float | None) -> None:
    from taskexp import validation as check
    from taskexp.reporting.render import FORMATS

    if fmt not in FORMATS:
        raise TaskexpError(f"unknown format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    if table not in TABLES:
        raise TaskexpError(f"unknown table {table!r}; choose one of: {', '.join(TABLES)}")
    if compare not in (None, "thesis"):
        raise TaskexpError(f"--compare takes 'thesis', got {compare!r}")
    if eval_mode not in ("stochastic", "deterministic"):
        raise TaskexpError(f"--eval must be stochastic or deterministic, got {eval_mode!r}")
    if steps is not None and steps <= 0:
        raise TaskexpError(f"--steps must be positive, got {steps}")
    if power is not None:
        check.number("power", power)


def _learning_report(table, env, databases, mode, compare, stat, a, b, metric, filters, paired=False, claims_of=None):
    """The success/performance/action-norm tables, the improvement table or the claims report."""
    if table == "claims":
        from taskexp.reporting.claims import claims_report

        return claims_report(env, databases, mode, claims_of, **filters)
    if table in ("trainers", "physics"):
        from taskexp.reporting.comparison import COMPARISONS, comparison_report

        comparison = COMPARISONS[table]  # its field tells the sides apart: no filter by it (--trainer)
        return comparison_report(comparison, databases, env, mode, paired=paired,
                                 **{k: v for k, v in filters.items() if k != comparison.field})
    if table == "action-norms":
        from taskexp.reporting.action_norms import action_norms_report

        return action_norms_report(databases[0], env, **filters)
    from taskexp.reporting.runs import load_selection

    selection = load_selection(databases[0], env, mode, **filters)
    if table == "improvement":
        from taskexp.reporting.aggregates import improvement_report

        if a is None or b is None:
            raise TaskexpError("--table improvement needs --a and --b, e.g. --a taas:nsr=50 --b ppo")
        return improvement_report(selection, env, a, b, metric)
    from taskexp.reporting.learning_tables import learning_report

    return learning_report(selection, table, env, mode, compare=compare, stat=stat)


def _write(text: str, out: str | None) -> None:
    if out is None:
        typer.echo(text, nl=False)
        return
    try:
        with open(out, "w") as handle:
            handle.write(text)
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}: {exc.strerror}") from None
