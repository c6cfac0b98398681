"""``taskexp plot ...``: figures from stored results."""

from __future__ import annotations

import typer

from taskexp.cli.common import DbOption, EnvOption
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

    plot_entropy_vs_nsr(_records(db, env), out, title=f"{env}: entropy vs. NSR")
    typer.echo(f"wrote {out}")


@app.command("curves")
def curves(
    out: str = OutOption,
    env: str = EnvOption,
    std: str | None = typer.Option(None, help="Only these initial Stds (list or range).", show_default=False),
    nsr: str | None = typer.Option(None, help="Only these NSRs in percent (list or range).", show_default=False),
    method: str | None = typer.Option(None, help=("Only runs of these methods (comma list, e.g. ppo,taas)."
        ), show_default=False),
    metric: str = typer.Option("mean_return", help="mean_return (undiscounted) or performance (discounted)."),
    curve: str = typer.Option("curve", help=(
        "curve: the periodic evaluation (stochastic policy); train_curve: the training episodes of every update."
        )),
    steps: int | None = typer.Option(None, help="Only runs of this many training steps.", show_default=False),
    db: str | None = DbOption,
) -> None:
    """Mean learning curves with 95 % confidence bands over seeds."""
    from taskexp.reporting.plots import plot_learning_curves
    from taskexp.reporting.runs import load_selection, selection_curves
    from taskexp.storage import Database

    if metric not in ("mean_return", "performance"):
        raise TaskexpError(f"--metric must be mean_return or performance, got {metric!r}")
    database = Database(db, create=False)
    selection = _filtered(load_selection(database, env, steps=steps), std, nsr, method)
    frame = selection_curves(database, selection, curve)
    source = "periodic evaluation" if curve == "curve" else "training episodes"
    plot_learning_curves(frame, out, metric, title=f"{env}: learning curves, {source} (mean and 95 % CI over seeds)",
                         ylabel=f"{'discounted' if metric == 'performance' else 'mean'} return ({source})")
    for note in selection.notes:
        typer.echo(note, err=True)
    typer.echo(f"wrote {out}")


def _filtered(selection, std: str | None, nsr: str | None, method: str | None):
    """``selection`` restricted to the given Stds, NSRs (of methods that have one) and methods."""
    import math

    from taskexp.cli.ranges import parse_values
    from taskexp.reporting.runs import Selection

    stds = parse_values(std) if std else None
    nsrs = parse_values(nsr) if nsr else None
    methods = [m.strip() for m in method.split(",")] if method else None

    def among(value, values) -> bool:  # an option a method does not have (None) passes its filter
        return values is None or value is None or any(math.isclose(value, v) for v in values)

    def keep(cell) -> bool:
        return among(cell.std, stds) and among(cell.nsr, nsrs) and (methods is None or cell.method in methods)

    runs = selection.runs[[keep(cell) for cell in selection.runs["cell"]]]
    return Selection(runs.reset_index(drop=True), selection.notes)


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
    import numpy as np

    from taskexp.cli.ranges import parse_values
    from taskexp.exploration.measure import robot_for_env
    from taskexp.reporting.plots import plot_sample_patterns

    robot = robot_for_env(env)
    if count < 2 or not 0 < norm < float("inf") or configs < 1:
        raise TaskexpError("--samples must be at least 2, --configs at least 1 and --norm finite and positive")
    reference = robot.sample_configurations(np.random.default_rng(seed), configs)
    if q is None:
        configuration = robot.sample_configurations(np.random.default_rng(seed), 1)[0]
    else:
        configuration = np.array(parse_values(q))
        if configuration.shape != (robot.n,):
            raise TaskexpError(f"--q needs {robot.n} joint angles, got {configuration.size}")
    plot_sample_patterns(robot, configuration, out, norm=norm, samples=count, seed=seed,
                         norm_scaling=_norm_scaling(norm_scaling), reference=reference)
    typer.echo(f"wrote {out}")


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
    import numpy as np

    from taskexp.cli.ranges import parse_values
    from taskexp.envs import get_env_spec
    from taskexp.exploration.measure import robot_for_env
    from taskexp.reporting.traces import nsr_traces, plot_nsr_traces

    spec = get_env_spec(env)
    robot = robot_for_env(env)
    nsrs = parse_values(nsr)
    if any(not 0 <= value <= 100 for value in nsrs):
        raise TaskexpError(f"--nsr values must lie in [0, 100] percent, got {nsr}")
    if std <= 0:
        raise TaskexpError(f"--std must be positive, got {std:g}")
    steps = spec.horizon if steps is None else steps
    if q is None:
        fraction = 1.0 if robot.m == 2 else 0.8
        start = robot.sample_configurations(np.random.default_rng(seed), 1, fraction)[0]
    else:
        start = np.array(parse_values(q))
    positions = nsr_traces(robot, start, nsrs, steps, seed, std)
    plot_nsr_traces(robot, start, positions, nsrs, out,
                    title=f"{env}: end-effector traces, {steps} steps, σ_old = {std:g}, seed {seed}")
    typer.echo(f"wrote {out}")
