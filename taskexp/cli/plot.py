"""``taskexp plot ...``: figures from stored results."""

from __future__ import annotations

import typer

from taskexp import validation as check
from taskexp.cli.common import DbOption, DbsOption, EnvOption, open_databases
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Draw figures from the results database.")

OutOption = typer.Option(..., "--out", help="Output image file (PNG, PDF or SVG).")
NormScalingOption = typer.Option("mean", "--norm-scaling", help=(
    "Jacobian methods measured with this norm scaling: mean (one σ_v per method, E‖u‖² exact on average over "
    "configurations; the thesis' reading) or per-config."
    ))


def _norm_scaling(value: str) -> str:
    from taskexp.exploration.noise import NORM_SCALINGS

    if value not in NORM_SCALINGS:
        raise TaskexpError(f"--norm-scaling must be one of {', '.join(NORM_SCALINGS)}, got {value!r}")
    return value


def _records(db: str | None, env: str, norm_scaling: str | None = None) -> list[dict]:
    """Stored entropy rows of ``env`` (at ``norm_scaling``, or with none), one series of configurations per scope."""
    from taskexp.reporting.entropy_table import one_series, stored_entropy_records
    from taskexp.storage import Database

    records = stored_entropy_records(Database(db, create=False), env)
    return one_series([r for r in records if norm_scaling is None or r["norm_scaling"] in (None, norm_scaling)])


@app.command("entropy")
def entropy(
    out: str = OutOption,
    env: str = EnvOption,
    norm: float = typer.Option(0.5, help="Mean squared action norm of the curve."),
    norm_scaling: str = NormScalingOption,
    db: str | None = DbOption,
) -> None:
    """Local entropy against the Jacobian power p (thesis Fig. 4.6)."""
    from taskexp.reporting.plots import plot_entropy_vs_power

    out = check.output_file("out", out)
    check.number("norm", norm, positive=True)
    norm_scaling = _norm_scaling(norm_scaling)
    plot_entropy_vs_power(_records(db, env, norm_scaling), out, norm, norm_scaling=norm_scaling,
                          title=f"{env}: local entropy vs. power (E‖u‖² = {norm:g}, {norm_scaling} scaling)")
    typer.echo(f"wrote {out}")


@app.command("norm")
def norm_curve(
    out: str = OutOption,
    env: str = EnvOption,
    norm_scaling: str = NormScalingOption,
    db: str | None = DbOption,
) -> None:
    """Local entropy against the RMS action norm, one line per method (thesis Fig. 4.5)."""
    from taskexp.reporting.plots import plot_entropy_vs_norm

    out = check.output_file("out", out)
    norm_scaling = _norm_scaling(norm_scaling)
    plot_entropy_vs_norm(_records(db, env, norm_scaling), out, norm_scaling=norm_scaling,
                         title=f"{env}: local entropy vs. action norm ({norm_scaling} scaling)")
    typer.echo(f"wrote {out}")


@app.command("nsr")
def nsr_curve(
    out: str = OutOption,
    env: str = EnvOption,
    db: str | None = DbOption,
) -> None:
    """Local and global entropy against Null Space Reduction (thesis Fig. 4.8)."""
    from taskexp.reporting.plots import plot_entropy_vs_nsr

    out = check.output_file("out", out)
    plot_entropy_vs_nsr(_records(db, env), out, title=f"{env}: entropy vs. NSR")
    typer.echo(f"wrote {out}")


@app.command("curves")
def curves(
    out: str = OutOption,
    env: str = EnvOption,
    method: str | None = typer.Option(None, help=(
        "Only runs of these methods (comma list, e.g. ppo,rrl,tsb for thesis Fig. 5.4)."), show_default=False),
    std: str | None = typer.Option(None, help="Only these initial Stds (list or range).", show_default=False),
    nsr: str | None = typer.Option(None, help="Only these NSRs in percent (list or range).", show_default=False),
    bias_init: str | None = typer.Option(None, "--bias-init", help=(
        "TSB runs of these bias initialisations (comma list; Fig. 5.8: well-informed,shifted,wide); default: "
        "well-informed, the one `taskexp sweep --method tsb` runs (Fig. 5.4), where stored, else all."),
        show_default=False),
    seeds: str | None = typer.Option(None, help=(
        "Only these seeds (list or range, e.g. 0..4 for 5 trials per curve as in Fig. 5.8)."), show_default=False),
    metric: str = typer.Option("performance", help=(
        "performance (discounted return, the thesis' 'performance'), mean_return (undiscounted), or, from the "
        "periodic evaluation only, success or rms_action_norm.")),
    curve: str = typer.Option("train_curve", help=(
        "train_curve: the training episodes of every update (one point per update, step 0 = untrained policy; "
        "thesis Fig. 5.4); curve: the periodic evaluation (stochastic policy, every 20 updates by default).")),
    until: int | None = typer.Option(None, help=(
        "Only the points at steps ≤ this (Fig. 5.8 right: 300000)."), show_default=False),
    zoom: int | None = typer.Option(None, help=(
        "Add a right panel with the steps ≤ this (Fig. 5.8: full training and the first 300000 steps)."
        ), show_default=False),
    steps: int | None = typer.Option(None, help="Only runs of this many training steps.", show_default=False),
    power: float | None = typer.Option(None, help="Only runs of this Jacobian power (methods that have one).",
                                       show_default=False),
    trainer: str | None = typer.Option(None, help="Only runs of this trainer (sb3, batched).", show_default=False),
    db: str | None = DbOption,
) -> None:
    """Mean learning curves with 95 % Student-t confidence bands over seeds (thesis Figs. 5.4 and 5.8).

    At most 10 curves share a panel; more are drawn one panel per Std (at most 8), and a larger selection is
    refused: choose with --std, --nsr or --method."""
    from taskexp.reporting.plots import CURVE_METRICS, plot_learning_curves
    from taskexp.reporting.runs import CURVE_KINDS, load_selection, selection_curves
    from taskexp.storage import Database

    out = check.output_file("out", out)
    if metric not in CURVE_METRICS:
        raise TaskexpError(f"--metric must be one of {', '.join(CURVE_METRICS)}, got {metric!r}")
    if curve not in CURVE_KINDS:
        raise TaskexpError(f"--curve must be one of {', '.join(CURVE_KINDS)}, got {curve!r}")
    for flag, value in (("--until", until), ("--zoom", zoom)):
        if value is not None and value <= 0:
            raise TaskexpError(f"{flag} must be a positive number of steps, got {value}")
    if zoom is not None and until is not None and zoom >= until:
        raise TaskexpError(f"--zoom ({zoom:,}) must be below --until ({until:,})")
    if power is not None:
        check.number("power", power)
    database = Database(db, create=False)
    selection = _filtered(load_selection(database, env, steps=steps, power=power, trainer=trainer), std, nsr, method,
                          bias_init, seeds, default_bias_init=True)
    frame = selection_curves(database, selection, curve)
    if frame.empty and curve == "train_curve" and not selection.runs.empty:
        raise TaskexpError("no learning curves of the training episodes (train_curve rows) stored for this "
                           "selection; runs stored before schema 2 have only the periodic evaluation: --curve curve")
    if not frame.empty and (metric not in frame or frame[metric].isna().all()):
        hint = "; success and rms_action_norm come from --curve curve" if curve == "train_curve" else ""
        raise TaskexpError(f"the {curve} rows of this selection store no {metric}{hint}")
    warnings = plot_learning_curves(frame, out, metric, curve, until=until, zoom=zoom, subject=env)
    for note in [*selection.notes, *warnings]:
        typer.echo(note, err=True)
    typer.echo(f"wrote {out}")


def _filtered(selection, std: str | None, nsr: str | None, method: str | None, bias_init: str | None = None,
              seeds: str | None = None, default_bias_init: bool = False):
    """``selection`` restricted to the given Stds, NSRs and bias initialisations (of methods that have them),
    methods and seeds.

    :param default_bias_init: without ``bias_init``, keep only each method's default initialisation (as
        ``taskexp sweep --method tsb`` runs it) where it has runs of it, with a note on the others; else all.
    """
    import math

    from taskexp.cli.ranges import parse_values
    from taskexp.methods import get_method, parse_methods
    from taskexp.methods.bias_init import check_bias_init
    from taskexp.reporting.runs import Selection

    # (an option given as "" is an empty list, an error, never "no filter")
    stds = None if std is None else parse_values(std, field="std")
    nsrs = None if nsr is None else parse_values(nsr, field="nsr")
    methods = None if method is None else [m.name for m in parse_methods(method)]
    inits = None if bias_init is None else [check_bias_init(part.strip()) for part in bias_init.split(",")]
    chosen_seeds = None if seeds is None else _seeds(seeds)

    def among(value, values) -> bool:  # an option a method does not have (None) passes its filter
        return values is None or value is None or any(math.isclose(value, v) for v in values)

    def keep(cell) -> bool:
        return among(cell.std, stds) and among(cell.nsr, nsrs) and (methods is None or cell.method in methods)

    runs = _where(selection.runs, keep)
    with_default = {cell.method for cell in runs["cell"]
                    if cell.bias_init is not None and cell.bias_init == get_method(cell.method).defaults["bias_init"]}

    def initialised(cell) -> bool:
        if cell.bias_init is None or (inits is None and not default_bias_init):
            return True
        return cell.bias_init in inits if inits else cell.method not in with_default or \
            cell.bias_init == get_method(cell.method).defaults["bias_init"]

    hidden = sorted({cell.bias_init for cell in runs["cell"] if not initialised(cell)})
    runs = _where(runs, initialised)
    if chosen_seeds is not None:
        runs = runs[runs["seed"].isin(chosen_seeds)]
    cells = list(runs["cell"])
    absent = [f"method {name}" for name in methods or [] if all(cell.method != name for cell in cells)]
    absent += [f"bias init {init}" for init in inits or [] if all(cell.bias_init != init for cell in cells)]
    notes = [*selection.notes] + ([f"no runs of {', '.join(absent)} in this selection"] if absent else [])
    if hidden:
        notes.append(f"runs with bias init {', '.join(hidden)} are stored too: --bias-init names the ones to draw")
    return Selection(runs.reset_index(drop=True), notes)


def _where(runs, predicate):
    """The rows of ``runs`` whose cell satisfies ``predicate`` (also for no rows)."""
    import numpy as np

    return runs[np.array([predicate(cell) for cell in runs["cell"]], dtype=bool)]


def _seeds(text: str) -> list[int]:
    from taskexp.cli.ranges import parse_values

    values = parse_values(text, default_step=1, field="seeds")
    if any(value != int(value) or value < 0 for value in values):
        raise TaskexpError(f"--seeds needs whole non-negative numbers, got {text}")
    return [int(value) for value in values]


def _comparison_command(table: str):
    """``plot trainers`` / ``plot physics``: both sides' curves of :data:`taskexp.reporting.comparison.COMPARISONS`."""

    def command(
        out: str = OutOption,
        env: str = EnvOption,
        metric: str = typer.Option("performance", help="Curve metric: performance (discounted) or mean_return."),
        curve: str = typer.Option("train_curve", help="train_curve (training episodes of every update) or curve "
                                                      "(periodic evaluation)."),
        steps: int | None = typer.Option(None, help="Only runs of this many training steps.", show_default=False),
        db: list[str] | None = DbsOption,
    ) -> None:
        from taskexp.reporting.comparison import COMPARISONS, plot_comparison_curves
        from taskexp.reporting.runs import CURVE_KINDS

        out = check.output_file("out", out)
        if metric not in ("performance", "mean_return"):
            raise TaskexpError(f"--metric must be performance or mean_return, got {metric!r}")
        if curve not in CURVE_KINDS:
            raise TaskexpError(f"--curve must be one of {', '.join(CURVE_KINDS)}, got {curve!r}")
        if steps is not None:
            check.whole("steps", steps, 1, 10**9)
        plot_comparison_curves(COMPARISONS[table], open_databases(db), env, out, metric, curve, steps)
        typer.echo(f"wrote {out}")

    return command


app.command("trainers", help="Learning curves of the batched trainer overlaid on the SB3 reference's, one panel per "
            "cell with runs of both.")(_comparison_command("trainers"))
app.command("physics", help="Learning curves of the MuJoCo runs overlaid on the PyBullet runs', one panel per cell "
            "with runs of both engines (docs/tiago.md, MuJoCo backend).")(_comparison_command("physics"))


@app.command("bias")
def bias(
    out: str = OutOption,
    env: str = typer.Option("tiago-shelf", help="Environment of the TSB run."),
    seed: int = typer.Option(..., help="Seed of the TSB run."),
    bias_init: str = typer.Option("well-informed", "--bias-init", help=(
        "Bias initialisation of the run: well-informed, shifted or wide.")),
    figure: str = typer.Option("both", help=(
        "positions (thesis Fig. 5.5: goals against the learned bias means after training), tracking (Fig. 5.6: per "
        "world axis, bias mean and goal of every training episode over training) or both, one above the other.")),
    updates: int = typer.Option(5, help="positions: the goals of this many last updates."),
    std: float | None = typer.Option(None, help="The run's initial Std, where runs of several are stored.",
                                     show_default=False),
    steps: int | None = typer.Option(None, help="Only runs of this many training steps.", show_default=False),
    db: str | None = DbOption,
) -> None:
    """The learned bias of one TSB run (thesis Figs. 5.5 and 5.6), from its stored bias row."""
    from taskexp.envs import get_env_spec
    from taskexp.reporting.ch5_figures import BIAS_PANELS, plot_bias, stored_bias_row
    from taskexp.storage import Database

    out = check.output_file("out", out)
    check.seed(seed)
    get_env_spec(env)
    panels = {"both": BIAS_PANELS, **{panel: (panel,) for panel in BIAS_PANELS}}
    if figure not in panels:
        raise TaskexpError(f"--figure must be one of {', '.join(panels)}, got {figure!r}")
    if updates < 1:
        raise TaskexpError(f"--updates must be at least 1, got {updates}")
    row, notes = stored_bias_row(Database(db, create=False), env, seed, bias_init, steps, std)
    plot_bias(row, out, panels[figure], updates, title=f"{env}: the learned bias of TSB ({bias_init}), seed {seed}")
    for note in notes:
        typer.echo(note, err=True)
    typer.echo(f"wrote {out}")


@app.command("profiles")
def profiles(
    out: str = OutOption,
    env: str = EnvOption,
    std: str | None = typer.Option(None, help=("Only these initial Stds (the tasks pooled; list or range)."
        ), show_default=False),
    nsr: str | None = typer.Option(None, help="Only these NSRs in percent (list or range).", show_default=False),
    method: str | None = typer.Option(None, help="Only runs of these methods (comma list).", show_default=False),
    metric: str = typer.Option("performance", help="Score: performance (discounted return), success or action-norm."),
    eval_mode: str = typer.Option("stochastic", "--eval", help="stochastic or deterministic evaluation."),
    steps: int | None = typer.Option(None, help="Only runs of this many training steps.", show_default=False),
    db: str | None = DbOption,
) -> None:
    """Performance profiles: fraction of runs above a score threshold, with stratified-bootstrap 95 % bands
    (Agarwal et al. 2021); one line per method and NSR, its Stds pooled as tasks."""
    from taskexp.reporting.aggregates import profile_curves
    from taskexp.reporting.plots import plot_profiles
    from taskexp.reporting.runs import load_selection
    from taskexp.storage import Database

    out = check.output_file("out", out)
    if eval_mode not in ("stochastic", "deterministic"):
        raise TaskexpError(f"--eval must be stochastic or deterministic, got {eval_mode!r}")
    selection = _filtered(load_selection(Database(db, create=False), env, eval_mode, steps=steps), std, nsr, method)
    thresholds, curves_by_column = profile_curves(selection, metric)
    plot_profiles(thresholds, curves_by_column, out, metric,
                  title=f"{env}: performance profiles ({eval_mode} evaluation, 95 % stratified-bootstrap bands)")
    for note in selection.notes:
        typer.echo(note, err=True)
    typer.echo(f"wrote {out}")


@app.command("samples")
def samples(
    out: str = OutOption,
    env: str = typer.Option("planar-reach", help="Environment (planar robots only)."),
    q: str | None = typer.Option(None, help=("Joint configuration as a comma list (default: a seeded random one)."
        ), show_default=False),
    norm: float = typer.Option(0.5, help="Mean squared action norm of every method."),
    count: int = typer.Option(200, "--samples", help="Samples per method."),
    seed: int = typer.Option(0, help="Seed of the configuration and the noise."),
    norm_scaling: str = typer.Option("mean", "--norm-scaling", help=(
        "mean: each Jacobian method's σ_v gives E‖u‖² = --norm on average over --configs random configurations (as in "
        "`taskexp entropy --seed S`); per-config: exactly at this configuration."
        )),
    configs: int = typer.Option(100, help=(
        "Random configurations (seeded like `taskexp entropy --seed`) that fix σ_v under mean scaling."
        )),
) -> None:
    """Task-space sample patterns of joint noise and Jacobian methods at one configuration (thesis Fig. 4.7)."""
    from taskexp.cli.ranges import parse_values
    from taskexp.reporting.requests import SamplePatternsRequest

    configuration = None if q is None else tuple(parse_values(q, field="q"))
    request = SamplePatternsRequest(out, env, configuration, norm, count, seed, norm_scaling, configs)
    request.draw()
    typer.echo(f"wrote {request.out}")


@app.command("traces")
def traces(
    out: str = OutOption,
    env: str = typer.Option("planar-reach", help=(
        "Environment whose robot is rolled out (planar-reach, tiago-reach, tiago-shelf)."
        )),
    nsr: str = typer.Option("0,90", help="Null Space Reductions in percent, one trace each (thesis: 0,90)."),
    steps: int | None = typer.Option(None, help=("Control steps per trace (default: the env's horizon)."
        ), show_default=False),
    std: float = typer.Option(1.0, help="Joint-space standard deviation σ_old the NSR is relative to (thesis: 1.0)."),
    q: str | None = typer.Option(None, help=(
        "Start configuration as a comma list (default: a seeded draw as in the env: full joint space for planar, "
        "central 80 % for TIAGo)."
        ), show_default=False),
    seed: int = typer.Option(0, help="Seed of the start configuration and of the noise (the same for every NSR)."),
) -> None:
    """End-effector traces of the kinematic random policy for several NSR values from one start (thesis Fig. 4.9)."""
    from taskexp.cli.ranges import parse_values
    from taskexp.reporting.requests import TracesRequest

    start = None if q is None else tuple(parse_values(q, field="q"))
    request = TracesRequest(out, env, tuple(parse_values(nsr, field="nsr")), steps, std, start, seed)
    request.draw()
    typer.echo(f"wrote {request.out}")
