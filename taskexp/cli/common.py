"""Options and helpers shared by the CLI commands."""

from __future__ import annotations

import typer

from taskexp.errors import TaskexpError

DB_HELP = "Results database: a path or an SQLAlchemy URL (default: $TASKEXP_DB, else results/taskexp.sqlite)."

DbOption = typer.Option(None, "--db", help=DB_HELP, show_default=False)


def require_positive(name: str, value: float) -> None:
    if value <= 0:
        raise TaskexpError(f"{name} must be positive, got {value:g}")

EnvOption = typer.Option("planar-reach", help="Environment: planar-reach, tiago-reach or tiago-shelf.")
MethodOption = typer.Option("taas", help="taas (Task-Space-Aware Action Sampling) or ppo (SB3's diagonal Gaussian; ignores --nsr and --power).")
PowerOption = typer.Option(0.0, help="Jacobian power p of TAAS (thesis: 0).")
StepsOption = typer.Option(500_000, help="Environment steps of training per run.")


def stderr_console():
    """A rich console on stderr, for progress displays that must not mix with results on stdout."""
    from rich.console import Console

    return Console(stderr=True)
