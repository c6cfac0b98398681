"""Build the list of entropy measurements a user asked for and run them against the database."""

from __future__ import annotations

from typing import Callable, Iterable

from taskexp.envs import get_env_spec
from taskexp.errors import TaskexpError
from taskexp.exploration.measure import EntropyRow, EntropySpec, measure
from taskexp.jobs.cached import run_cached
from taskexp.robots import Robot, load
from taskexp.storage import Database


def robot_for_env(env: str) -> Robot:
    """The kinematic model of ``env``'s robot (with the environment's control period)."""
    spec = get_env_spec(env)
    return load(spec.robot, **dict(spec.robot_options))


def power_specs(env: str, powers: Iterable[float], norms: Iterable[float], scope: str, configs: int,
                samples: int, seed: int, horizon: int | None = None, bins: int | None = None) -> list[EntropySpec]:
    """Joint-space baseline plus one Jacobian method per power, for every norm (Figs. 4.5, 4.6)."""
    specs = []
    for norm in norms:
        specs.append(EntropySpec(env, "joint", None, None, scope, norm, configs, samples, seed, horizon, bins))
        specs += [EntropySpec(env, "jacobian", float(p), None, scope, norm, configs, samples, seed, horizon, bins)
                  for p in powers]
    return specs


def nsr_specs(env: str, nsrs: Iterable[float], norms: Iterable[float], scope: str, configs: int, samples: int,
              seed: int, horizon: int | None = None, bins: int | None = None) -> list[EntropySpec]:
    """TAAS (p = 0) with each Null Space Reduction, for every norm (Fig. 4.8)."""
    specs = []
    for norm in norms:
        for nsr in nsrs:
            if not 0 <= nsr <= 100:
                raise TaskexpError(f"NSR must lie in [0, 100] percent, got {nsr:g}")
            specs.append(EntropySpec(env, "taas", 0.0, float(nsr), scope, norm, configs, samples, seed, horizon, bins))
    return specs


def validate(spec: EntropySpec) -> None:
    for name in ("configs", "samples", "horizon", "bins"):
        value = getattr(spec, name)
        if value is not None and value <= 0:
            raise TaskexpError(f"--{name} must be a positive count, got {value}")
    if spec.scope == "local" and spec.samples < 2:
        raise TaskexpError("--samples must be at least 2 to fit a Gaussian")
    if spec.norm <= 0:
        raise TaskexpError(f"--norm must be positive, got {spec.norm:g}")
    if spec.scope not in ("local", "global"):
        raise TaskexpError(f"--scope must be local or global, got {spec.scope!r}")


def run_entropy(db: Database, specs: list[EntropySpec], force: bool = False,
                on_row: Callable[[EntropySpec, bool], None] | None = None) -> list[tuple[EntropySpec, EntropyRow, bool]]:
    """Measure every spec (or reuse its stored row).

    :param on_row: called after each row with ``(spec, reused)`` (for progress display).
    :return: ``(spec, row, reused)`` per spec, in order.
    """
    for spec in specs:
        validate(spec)
    robots: dict[str, Robot] = {}
    out = []
    for spec in specs:
        robot = robots.setdefault(spec.env, robot_for_env(spec.env))
        rows, reused = run_cached(db, spec.to_config(), lambda: [("entropy", measure(spec, robot).to_dict())],
                                  seed=spec.seed, force=force)
        out.append((spec, EntropyRow(**rows[0][1]), reused))
        if on_row:
            on_row(spec, reused)
    return out
