"""Options and helpers shared by the CLI commands (help texts are built from the registries)."""

from __future__ import annotations

import functools
import inspect
import typing
from collections.abc import Callable, Iterable
from typing import Annotated, Any, Literal, TypeVar

import typer
import typer.core

from taskexp.envs import env_help
from taskexp.methods import OPTIONS, Method, Option, method_help, option_users
from taskexp.trainers.registry import trainer_help

Command = TypeVar("Command", bound=Callable[..., Any])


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
AdvantageNormalisationOption = typer.Option(
    None, "--advantage-normalisation", show_default=False,
    help="minibatch (SB3's, the default) or rewarded-updates (normalise only in updates with a rewarded "
         "episode; an ablation for sparse rewards, sb3 trainer only).")
TrainerOption = typer.Option(None, help=trainer_help(), show_default=False)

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


def _option_help(option: Option, sweep: bool) -> str:
    """The CLI help of a method option: the methods that use it, its declared help, its default."""
    users = ", ".join(method.name for method in option_users(option.name))
    values = ("a list or range, " if option.kind is not str else "a comma list, ") if sweep else ""
    default = option.sweep_default if sweep and option.sweep_default is not None else option.shown_default
    return f"{users}: {option.help}; {values}default {default}."


def _option_parameter(option: Option, sweep: bool) -> inspect.Parameter:
    """The Typer parameter of a method option: a value of its kind (``train``) or a list of them as text (``sweep``)."""
    kind = str if sweep else option.kind
    info = typer.Option(option.flag, help=_option_help(option, sweep), show_default=False, metavar=option.metavar)
    return inspect.Parameter(option.name, inspect.Parameter.KEYWORD_ONLY, default=None,
                             annotation=Annotated[kind | None, info])


#: Defaults of the parameters of a command that :func:`with_run_options` replaces: by one CLI option per method
#: option, and by the options every learning run takes (:func:`_run_parameters`).
MethodOptions: Any = object()
RunOptions: Any = object()


def _run_parameters() -> list[inspect.Parameter]:
    """The CLI options of :class:`~taskexp.agents.config.RunConfig` fields that ``train`` and ``sweep`` share."""
    shared: list[tuple[str, Any, Any]] = [("advantage_normalisation", str, AdvantageNormalisationOption),
                                          ("trainer", str, TrainerOption), ("physics", Physics, PhysicsOption),
                                          ("robot", str, RobotOption), ("ee_link", str, EeLinkOption)]
    return [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=info, annotation=kind | None)
            for name, kind, info in shared]


def with_run_options(sweep: bool) -> Callable[[Command], Command]:
    """Give a Typer command its CLI options of learning runs and pass their values to it as dicts (``None``: not
    given): in place of its parameter whose default is :data:`MethodOptions`, one option per method option
    (:data:`taskexp.methods.OPTIONS`, declared by the methods: single values of the option's kind for ``train``,
    texts of lists for ``sweep``, :func:`sweep_option_values`); in place of the one whose default is
    :data:`RunOptions`, the shared options of :func:`_run_parameters`."""

    def decorate(command: Command) -> Command:
        hints = typing.get_type_hints(command, include_extras=True)
        groups = {MethodOptions: [_option_parameter(option, sweep) for option in OPTIONS.values()],
                  RunOptions: _run_parameters()}
        targets: dict[str, list[str]] = {}
        parameters = []
        for parameter in inspect.signature(command).parameters.values():
            group = next((group for marker, group in groups.items() if parameter.default is marker), None)
            if group is not None:
                targets[parameter.name] = [member.name for member in group]
                parameters += group
            else:
                parameters.append(parameter.replace(kind=inspect.Parameter.KEYWORD_ONLY,
                                                    annotation=hints.get(parameter.name, parameter.annotation)))

        @functools.wraps(command)
        def with_options(**values: Any) -> Any:
            for target, names in targets.items():
                values[target] = {name: values.pop(name) for name in names}
            return command(**values)

        with_options.__signature__ = inspect.Signature(parameters)  # type: ignore[attr-defined]
        with_options.__annotations__ = {parameter.name: parameter.annotation for parameter in parameters}
        return typing.cast(Command, with_options)

    return decorate


def sweep_option_values(texts: dict[str, str | None], methods: Iterable[Method]) -> dict[str, list | None]:
    """The values of each method option of a sweep: its comma list or range (:func:`taskexp.cli.ranges.parse_values`
    for numbers), else its :attr:`~taskexp.methods.base.Option.sweep_default` where one of ``methods`` uses it,
    else ``None`` (the default)."""
    from taskexp.cli.ranges import parse_values

    used = {name for method in methods for name in method.options}
    values: dict[str, list | None] = {}
    for name, option in OPTIONS.items():
        text = texts.get(name)
        if text is None and name in used:
            text = option.sweep_default
        if text is None:
            values[name] = None
        elif option.kind is str:
            values[name] = [part.strip() for part in text.split(",")]
        else:
            values[name] = parse_values(text, field=name)
    return values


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
