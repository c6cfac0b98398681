"""Options and helpers shared by the CLI commands (help texts are built from the registries)."""

from __future__ import annotations

import typer
import typer.core

from taskexp.envs import env_help
from taskexp.methods import method_help


def _show_no_type_for_switches() -> None:
    """Typer's help shows every option's type (``--failed <bool>``), also for switches, which take no
    value; show none for them (``--help`` included), as click does."""
    option = typer.core.TyperOption
    shown = getattr(option, "display_type_rich", None)
    if shown is None or getattr(shown, "taskexp_switches", False):
        return

    def display_type_rich(self, ctx):
        return None if getattr(self, "is_flag", False) and not getattr(self, "count", False) else shown(self, ctx)

    display_type_rich.taskexp_switches = True  # type: ignore[attr-defined]
    option.display_type_rich = display_type_rich  # type: ignore[method-assign]


_show_no_type_for_switches()

DB_HELP = "Results database: a path or an SQLAlchemy URL (default: $TASKEXP_DB, else results/taskexp.sqlite)."

DbOption = typer.Option(None, "--db", help=DB_HELP, show_default=False)
DbsOption = typer.Option(None, "--db", show_default=False,
                         help=DB_HELP + " Repeat --db to read several together: --db a.sqlite --db b.sqlite.")
EnvOption = typer.Option("planar-reach", help=f"Environment: {env_help()}.")
MethodOption = typer.Option("taas", help=f"Method: {method_help()}.")
MethodsOption = typer.Option("taas", help=f"Method or comma list of methods: {method_help()}.")
StepsOption = typer.Option(None, help="Environment steps of training per run (default: the thesis' length for "
                                      "the environment: 0.5 M planar, 1 M tiago-reach, 3 M tiago-shelf).",
                           show_default=False)
BiasInitOption = typer.Option(None, "--bias-init", help="TSB: initial bias distribution (well-informed, shifted, "
                                                        "wide; default well-informed).", show_default=False)
ControllerGainOption = typer.Option(
    None, "--controller-gain", show_default=False,
    help="RRL, TSB: gain G of the base action, u = a + G·b (a deviation: the thesis has none, G = 1; default 1).")
BiasSigmaOption = typer.Option(
    None, "--bias-sigma", show_default=False,
    help="TSB: reading of '2σ covers all goals': covering (2σ = the goal region's covering radius, the default) "
         "or half-extent (2σ = half the region's largest extent, spec A5).")
AdvantageNormalisationOption = typer.Option(
    None, "--advantage-normalisation", show_default=False,
    help="minibatch (SB3's, the default) or rewarded-updates (normalise only in updates with a rewarded "
         "episode; an ablation for sparse rewards, sb3 trainer only).")
TrainerOption = typer.Option(None, help="sb3 (one Stable-Baselines3 PPO per run, the reference) or batched (all "
                                        "seeds of a group in one network); default: batched where it runs the "
                                        "environment (planar-reach, tiago-reach, tiago-shelf) and the method (ppo, "
                                        "taas), else sb3.",
                             show_default=False)


def stderr_console():
    """A rich console on stderr, for progress displays that must not mix with results on stdout."""
    from rich.console import Console

    return Console(stderr=True)


def open_databases(locations: list[str] | None) -> list:
    """The databases named by repeated ``--db`` options (none: the default one), opened read-only."""
    from taskexp.storage import Database

    names: list[str | None] = list(locations) if locations else [None]
    return [Database(location, create=False) for location in names]
