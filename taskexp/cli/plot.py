"""``taskexp plot ...``: figures from stored results."""

from __future__ import annotations

from typing import Optional

import typer

from taskexp.cli.common import DbOption, EnvOption
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Draw figures from the results database.")

OutOption = typer.Option(..., "--out", help="Output image file (PNG, PDF or SVG).")


def _records(db: str | None, env: str) -> list[dict]:
    from taskexp.reporting.entropy_table import stored_entropy_records
    from taskexp.storage import Database

    return stored_entropy_records(Database(db, create=False), env)


@app.command("entropy")
def entropy(
    out: str = OutOption,
    env: str = EnvOption,
    norm: float = typer.Option(0.5, help="Mean squared action norm of the curve."),
    db: Optional[str] = DbOption,
) -> None:
    """Local entropy against the Jacobian power p (thesis Fig. 4.6)."""
    from taskexp.reporting.plots import plot_entropy_vs_power

    plot_entropy_vs_power(_records(db, env), out, norm, title=f"{env}: local entropy vs. power (E‖u‖² = {norm:g})")
    typer.echo(f"wrote {out}")


@app.command("norm")
def norm_curve(
    out: str = OutOption,
    env: str = EnvOption,
    db: Optional[str] = DbOption,
) -> None:
    """Local entropy against the RMS action norm, one line per method (thesis Fig. 4.5)."""
    from taskexp.reporting.plots import plot_entropy_vs_norm

    plot_entropy_vs_norm(_records(db, env), out, title=f"{env}: local entropy vs. action norm")
    typer.echo(f"wrote {out}")


@app.command("nsr")
def nsr_curve(
    out: str = OutOption,
    env: str = EnvOption,
    db: Optional[str] = DbOption,
) -> None:
    """Local and global entropy against Null Space Reduction (thesis Fig. 4.8)."""
    from taskexp.reporting.plots import plot_entropy_vs_nsr

    plot_entropy_vs_nsr(_records(db, env), out, title=f"{env}: entropy vs. NSR")
    typer.echo(f"wrote {out}")


@app.command("curves")
def curves(
    out: str = OutOption,
    env: str = EnvOption,
    std: Optional[str] = typer.Option(None, help="Only these initial Stds (list or range).", show_default=False),
    nsr: Optional[str] = typer.Option(None, help="Only these NSRs in percent (list or range).", show_default=False),
    method: Optional[str] = typer.Option(None, help="Only runs of this method (taas or ppo).", show_default=False),
    metric: str = typer.Option("mean_return", help="mean_return (undiscounted) or performance (discounted)."),
    db: Optional[str] = DbOption,
) -> None:
    """Mean learning curves with 95 % confidence bands over seeds."""
    import numpy as np

    from taskexp.cli.ranges import parse_values
    from taskexp.reporting.learning_tables import learning_curves
    from taskexp.reporting.plots import plot_learning_curves
    from taskexp.storage import Database

    if metric not in ("mean_return", "performance"):
        raise TaskexpError(f"--metric must be mean_return or performance, got {metric!r}")
    frame = learning_curves(Database(db, create=False), env)
    if not frame.empty:
        if std:
            frame = frame[np.isin(frame["std"], parse_values(std))]
        if nsr:
            frame = frame[np.isin(frame["nsr"].astype(float), parse_values(nsr))]
        if method:
            frame = frame[frame["method"] == method]
    plot_learning_curves(frame, out, metric, title=f"{env}: learning curves (mean and 95 % CI over seeds)")
    typer.echo(f"wrote {out}")


@app.command("samples")
def samples(
    out: str = OutOption,
    env: str = typer.Option("planar-reach", help="Environment (planar robots only)."),
    q: Optional[str] = typer.Option(None, help="Joint configuration as a comma list (default: a seeded random one).", show_default=False),
    norm: float = typer.Option(0.5, help="Mean squared action norm of every method."),
    count: int = typer.Option(200, "--samples", help="Samples per method."),
    seed: int = typer.Option(0, help="Seed of the configuration and the noise."),
) -> None:
    """Task-space sample patterns of joint noise and Jacobian methods at one configuration (thesis Fig. 4.7)."""
    import numpy as np

    from taskexp.cli.ranges import parse_values
    from taskexp.exploration.runner import robot_for_env
    from taskexp.reporting.plots import plot_sample_patterns

    robot = robot_for_env(env)
    if count < 2 or norm <= 0:
        raise TaskexpError("--samples must be at least 2 and --norm positive")
    if q is None:
        configuration = robot.sample_configurations(np.random.default_rng(seed), 1)[0]
    else:
        configuration = np.array(parse_values(q))
        if configuration.shape != (robot.n,):
            raise TaskexpError(f"--q needs {robot.n} joint angles, got {configuration.size}")
    plot_sample_patterns(robot, configuration, out, norm=norm, samples=count, seed=seed)
    typer.echo(f"wrote {out}")


@app.command("traces")
def traces(
    out: str = OutOption,
    env: str = typer.Option("planar-reach", help="Environment whose robot is rolled out (planar-reach, tiago-reach, tiago-shelf)."),
    nsr: str = typer.Option("0,90", help="Null Space Reductions in percent, one trace each (thesis: 0,90)."),
    steps: Optional[int] = typer.Option(None, help="Control steps per trace (default: the env's horizon).", show_default=False),
    std: float = typer.Option(1.0, help="Joint-space standard deviation σ_old the NSR is relative to (thesis: 1.0)."),
    q: Optional[str] = typer.Option(None, help="Start configuration as a comma list (default: a seeded draw as in the env: full joint space for planar, central 80 % for TIAGo).", show_default=False),
    seed: int = typer.Option(0, help="Seed of the start configuration and of the noise (the same for every NSR)."),
) -> None:
    """End-effector traces of the kinematic random policy for several NSR values from one start (thesis Fig. 4.9)."""
    import numpy as np

    from taskexp.cli.ranges import parse_values
    from taskexp.envs import get_env_spec
    from taskexp.exploration.runner import robot_for_env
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
