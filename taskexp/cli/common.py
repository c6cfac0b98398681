"""Options and helpers shared by the CLI commands (help texts are built from the registries)."""

from __future__ import annotations

from typing import Literal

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
BetaOption = typer.Option(
    None, "--beta", show_default=False,
    help="colored: exponent β of the action noise's power spectrum 1/f^β over each episode, in [0, 2] "
         "(0 white, 1 pink, 2 red; default 1).")
SdeSampleFreqOption = typer.Option(
    None, "--sde-sample-freq", show_default=False,
    help="gsde: steps between resamplings of the exploration matrix (SB3's sde_sample_freq; default -1: once per "
         "episode).")
AdvantageNormalisationOption = typer.Option(
    None, "--advantage-normalisation", show_default=False,
    help="minibatch (SB3's, the default) or rewarded-updates (normalise only in updates with a rewarded "
         "episode; an ablation for sparse rewards, sb3 trainer only).")
TrainerOption = typer.Option(None, help="sb3 (one Stable-Baselines3 PPO per run, the reference) or batched (all "
                                        "seeds of a group in one network); default: batched where it runs the "
                                        "environment (planar-reach, tiago-reach, tiago-shelf) and the method (ppo, "
                                        "taas), else sb3.",
                             show_default=False)

#: The values of ``--physics`` (:data:`taskexp.envs.PHYSICS_ENGINES`; Typer shows them as choices).
Physics = Literal["pybullet", "mujoco"]
PhysicsOption = typer.Option(
    None, "--physics", show_default=False,
    help="Physics engine of the TIAGo tasks: pybullet (the default; every stored run) or mujoco (the MuJoCo backend, "
         "docs/tiago.md); planar-reach has none. A MuJoCo run is stored and reported apart from its PyBullet twin.")

#: ``--robot`` and ``--ee-link`` of the environments that take a robot (``reach``; docs/arms.md).
RobotOption = typer.Option(
    None, "--robot", show_default=False,
    help="reach: the arm, panda, kuka-iiwa, tiago (robot v1, the TIAGo++ right arm) or a path to a .urdf file "
         "(stored with the file's SHA-256; docs/arms.md). Other environments have a fixed robot.")
EeLinkOption = typer.Option(
    None, "--ee-link", show_default=False,
    help="reach: the end-effector link (default: the arm's, or the unambiguous end of the URDF's revolute chain).")

SavePolicyOption = typer.Option(
    True, "--save-policy/--no-save-policy",
    help="Store each run's final policy in the artifact store beside the database (docs/runs-and-sweeps.md); "
         "not part of the run's configuration or key.")

TensorBoardOption = typer.Option(
    None, "--tensorboard", show_default=False, metavar="DIR",
    help="Write each run's TensorBoard event log below DIR, in DIR/<env>/<cell>/seed<N> (SB3's scalar names, x = "
         "environment steps; docs/runs-and-sweeps.md § TensorBoard); a stored run that is reused writes none. Not "
         "part of the run's configuration or key.")


def check_tensorboard(directory: str | None) -> str | None:
    """``--tensorboard DIR`` as an absolute path, refused (before anything runs) where it names a file or the
    ``tensorboard`` package is not installed."""
    import importlib.util
    from pathlib import Path

    from taskexp.errors import TaskexpError

    if directory is None:
        return None
    path = Path(directory).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise TaskexpError(f"--tensorboard {directory}: exists and is not a directory")
    if importlib.util.find_spec("tensorboard") is None:
        raise TaskexpError("--tensorboard needs the tensorboard package (pip install tensorboard)")
    return str(path)


def check_policy_store(database, save_policy: bool) -> None:
    """Refuse (before anything runs) to train into a database without an artifact store, unless told not to save."""
    from taskexp.errors import TaskexpError
    from taskexp.storage.artifacts import ENV_VAR

    if save_policy and database.artifacts is None:
        raise TaskexpError(f"database {database.url} has no artifact store for the trained policies (only an SQLite "
                           f"file has one beside it); set ${ENV_VAR} to a folder, or pass --no-save-policy")


def stderr_console():
    """A rich console on stderr, for progress displays that must not mix with results on stdout."""
    from rich.console import Console

    return Console(stderr=True)


def open_databases(locations: list[str] | None) -> list:
    """The databases named by repeated ``--db`` options (none: the default one), opened read-only."""
    from taskexp.storage import Database

    names: list[str | None] = list(locations) if locations else [None]
    return [Database(location, create=False) for location in names]
