"""``taskexp entropy``: local and global task-space entropy (thesis §4.6.1–4.6.2)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import typer

from taskexp.cli.common import DbOption, EeLinkOption, RobotOption, stderr_console
from taskexp.cli.ranges import parse_values
from taskexp.errors import ConfigError, TaskexpError

#: Smallest ``--std`` of ``--nsr`` without ``--norm``: below it E‖u‖² = n·σ_old² underflows to 0.
MIN_STD = 1e-150

#: Each measured method and the option that lists its values (the joint baseline comes with jacobian and colored).
METHOD_OPTIONS = {"jacobian": "power", "taas": "nsr", "colored": "beta"}

#: The exponents ``--method colored`` measures without ``--beta``: white, pink, red.
DEFAULT_BETAS = "0,1,2"

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def entropy(
    env: str = typer.Option("planar-reach", help=(
        "Environment whose robot is measured (planar-reach, tiago-reach, tiago-shelf; reach with --robot)."
        )),
    robot_name: str | None = RobotOption,
    ee_link: str | None = EeLinkOption,
    power: str | None = typer.Option(None, help=(
        "Jacobian powers p: a..b, a..b:step or a comma list (default: -1..2). The joint-space baseline is always added."
        ), show_default=False),
    step: float = typer.Option(0.5, help="Step for a..b ranges without :step."),
    norm: str | None = typer.Option(None, help=(
        "Mean squared action norm E‖u‖² (value, list or range) (default: 0.5 with --power; n·std² with --nsr)."
        ), show_default=False),
    nsr: str | None = typer.Option(None, help=(
        "Measure TAAS (p = 0) at these Null Space Reductions in percent, e.g. 0,50,90,99.9,100 (Fig. 4.8)."
        ), show_default=False),
    beta: str | None = typer.Option(None, help=(
        "Measure colored noise (the colored method's: per step joint noise, spectrum 1/f^β over each episode) at "
        f"these exponents in [0, 2] (default with --method colored: {DEFAULT_BETAS}); the joint baseline is added."
        ), show_default=False),
    method: str | None = typer.Option(None, help=(
        "jacobian (--power), taas (--nsr) or colored (--beta); default: the one whose values are given, else jacobian."
        ), show_default=False),
    std: float = typer.Option(1.0, help=(
        "Baseline joint std σ_old for --nsr (thesis: 1.0), per-step std σ for --beta; sets E‖u‖² = n·σ² unless "
        "--norm is given."
        )),
    scope: str = typer.Option("local", help=(
        "local: one step from each configuration; global: random-policy rollouts with a histogram estimate."
        )),
    configs: int = typer.Option(100, help="Random joint configurations (local) or start configurations (global)."),
    samples: int | None = typer.Option(None, help=(
        "Actions per configuration (local, default 100) or trajectories per start (global, default 3)."
        ), show_default=False),
    horizon: int | None = typer.Option(None, help=(
        "Steps per trajectory for --scope global, and the episode length of colored noise (default: the env's horizon)."
        ), show_default=False),
    bins: int = typer.Option(400, help=(
        "Histogram cells over the workspace for --scope global (400 → 20×20 in the plane)."
        )),
    seed: int = typer.Option(0, help=(
        "Seed of configurations and noise (same seed → same configurations for every method)."
        )),
    norm_scaling: str = typer.Option("mean", "--norm-scaling", help=(
        "How a Jacobian method's σ_v meets E‖u‖²: mean (one σ_v per method, E‖u‖² exact on average over the "
        "configurations: the thesis' reading) or per-config (exact at every configuration)."
        )),
    db: str | None = DbOption,
    json_output: bool = typer.Option(False, "--json", help="Print a JSON list of rows instead of the table."),
    force: bool = typer.Option(False, "--force", help=(
        "Measure again even if an identical measurement is stored (the old one is kept)."
        )),
) -> None:
    """Measure task-space entropy of joint-space noise, Jacobian methods of power p, TAAS with NSR, or colored noise.

    Every row is stored in the results database; identical measurements are reused. Pure kinematics (the
    robot's URDF forward kinematics and Jacobians): no physics engine is involved, so there is no --physics.
    """
    from taskexp import validation as check
    from taskexp.envs import env_id, get_env_spec
    from taskexp.exploration.measure import MAX_NORM, robot_for_env
    from taskexp.exploration.noise import NORM_SCALINGS
    from taskexp.jobs.entropy import colored_specs, nsr_specs, power_specs, run_entropy
    from taskexp.reporting.entropy_table import CONFIG_FIELDS, entropy_frame
    from taskexp.reporting.render import render
    from taskexp.storage import Database

    env = env_id(env, robot_name, ee_link)  # reach[panda]: stored as the measurement's env
    env_spec = get_env_spec(env)
    method = _chosen_method(method, {"power": power, "nsr": nsr, "beta": beta})
    if norm_scaling not in NORM_SCALINGS:
        raise TaskexpError(f"--norm-scaling must be one of {', '.join(NORM_SCALINGS)}, got {norm_scaling!r}")
    check.number("step", step, positive=True)
    robot = robot_for_env(env)
    check.number("std", std, high=math.sqrt(MAX_NORM / robot.n), positive=True)  # E‖u‖² = n·σ_old² ≤ MAX_NORM
    if samples is None:
        samples = 100 if scope == "local" else 3
    length = env_spec.horizon if horizon is None else horizon
    rollout = {"horizon": length, "bins": bins} if scope == "global" else {}
    # (an option given as "" is an empty list, an error, never the default)
    if method == "taas":
        if nsr is None:
            raise TaskexpError("--method taas needs --nsr (Null Space Reductions in percent, e.g. 0,50,90)")
        specs = nsr_specs(env, parse_values(nsr, step, "nsr"), _std_norms(norm, std, robot.n, step), scope, configs,
                          samples, seed, **rollout)
    elif method == "colored":
        betas = parse_values(DEFAULT_BETAS if beta is None else beta, step, "beta")
        specs = colored_specs(env, betas, _std_norms(norm, std, robot.n, step), scope, configs, samples, seed,
                              length, bins if scope == "global" else None)
    else:
        norms = [0.5] if norm is None else parse_values(norm, step, "norm")
        powers = parse_values("-1..2" if power is None else power, step, "power")
        specs = power_specs(env, powers, norms, scope, configs, samples, seed, **rollout, norm_scaling=norm_scaling)
    database = Database(db)

    from rich.progress import Progress

    with Progress(transient=True, console=stderr_console()) as progress:
        task = progress.add_task("measuring entropy", total=len(specs))
        results = run_entropy(database, specs, force=force, on_row=lambda *_: progress.advance(task))
    reused = sum(r for _, _, r in results)
    if json_output:
        # strict JSON: values that are not finite are null (EntropyRow), never NaN or Infinity
        typer.echo(json.dumps([{**row.to_dict(), "norm_scaling": spec.norm_scaling,
                                **({} if spec.beta is None else {"beta": spec.beta})} for spec, row, _ in results],
                              indent=2, allow_nan=False))
    else:
        records = [{**row.to_dict(), **{k: asdict(spec)[k] for k in CONFIG_FIELDS}} for spec, row, _ in results]
        typer.echo(render(entropy_frame(records, "terminal"), "terminal",
                          title=f"Task-space entropy (nats), {env}, {scope}"), nl=False)
    typer.echo(f"{len(results)} rows: {len(results) - reused} measured, {reused} reused from {database.url}", err=True)


def _chosen_method(method: str | None, values: dict[str, str | None]) -> str:
    """The method measured: ``--method`` or, without it, the one whose values option is given (else jacobian).

    :param values: the values options (``power``, ``nsr``, ``beta``) as given (``None``: not given).
    :raises TaskexpError: for two values options, an unknown method or one that does not take the option given.
    """
    given = [name for name, value in values.items() if value is not None]
    if len(given) > 1:
        raise TaskexpError(f"give either --{given[0]} or --{given[1]}, not both")
    if method is None:
        return next((m for m, option in METHOD_OPTIONS.items() if option in given), "jacobian")
    if method not in METHOD_OPTIONS:
        raise TaskexpError(f"--method must be one of {', '.join(METHOD_OPTIONS)}, got {method!r}")
    if given and given[0] != METHOD_OPTIONS[method]:
        raise TaskexpError(f"--{given[0]} does not apply to --method {method} (it takes --{METHOD_OPTIONS[method]})")
    return method


def _std_norms(norm: str | None, std: float, n: int, step: float) -> list[float]:
    """``--norm``'s values, or ``E‖u‖² = n·σ²`` of ``--std`` (``--nsr``, ``--beta``).

    :raises ConfigError: naming ``--std`` where ``n·σ²`` underflows to 0 (the norm is derived from it).
    """
    if norm is not None:
        return parse_values(norm, step, "norm")
    if n * std**2 == 0:
        raise ConfigError("std", f"must be at least {MIN_STD:g}: E‖u‖² = n·σ² = {n}·({std:g})² underflows to 0, "
                                 f"got {std:g}")
    return [n * std**2]
