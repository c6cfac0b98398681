"""``taskexp plot ...``: figures from stored results."""

from __future__ import annotations

from typing import Optional

import typer

from taskexp.cli.common import DbOption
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
    env: str = typer.Option("planar-reach", help="Environment."),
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
    env: str = typer.Option("planar-reach", help="Environment."),
    db: Optional[str] = DbOption,
) -> None:
    """Local entropy against the RMS action norm, one line per method (thesis Fig. 4.5)."""
    from taskexp.reporting.plots import plot_entropy_vs_norm

    plot_entropy_vs_norm(_records(db, env), out, title=f"{env}: local entropy vs. action norm")
    typer.echo(f"wrote {out}")


@app.command("nsr")
def nsr_curve(
    out: str = OutOption,
    env: str = typer.Option("planar-reach", help="Environment."),
    db: Optional[str] = DbOption,
) -> None:
    """Local and global entropy against Null Space Reduction (thesis Fig. 4.8)."""
    from taskexp.reporting.plots import plot_entropy_vs_nsr

    plot_entropy_vs_nsr(_records(db, env), out, title=f"{env}: entropy vs. NSR")
    typer.echo(f"wrote {out}")


@app.command("curves")
def curves(
    out: str = OutOption,
    env: str = typer.Option("planar-reach", help="Environment."),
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
