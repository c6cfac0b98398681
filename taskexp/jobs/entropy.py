"""Entropy jobs: build the measurements a user asked for and run them against the database.

Each :class:`~taskexp.exploration.measure.EntropySpec` is one job keyed by its configuration;
a stored result is reused unless ``force`` is given (:func:`taskexp.jobs.cached.run_cached`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial

from taskexp.exploration.measure import EntropyRow, EntropySpec, measure, robot_for_env
from taskexp.jobs.cached import run_cached
from taskexp.robots import Robot
from taskexp.storage import Database
from taskexp.trainers import ResultRows


def power_specs(env: str, powers: Iterable[float], norms: Iterable[float], scope: str, configs: int,
                samples: int, seed: int, horizon: int | None = None, bins: int | None = None,
                norm_scaling: str = "mean") -> list[EntropySpec]:
    """Joint-space baseline plus one Jacobian method per power, for every norm (Figs. 4.5, 4.6)."""
    specs = []
    for norm in norms:
        specs.append(EntropySpec(env, "joint", None, None, scope, norm, configs, samples, seed, horizon, bins))
        specs += [EntropySpec(env, "jacobian", float(p), None, scope, norm, configs, samples, seed, horizon, bins,
                              norm_scaling) for p in powers]
    return specs


def nsr_specs(env: str, nsrs: Iterable[float], norms: Iterable[float], scope: str, configs: int, samples: int,
              seed: int, horizon: int | None = None, bins: int | None = None) -> list[EntropySpec]:
    """TAAS (p = 0) with each Null Space Reduction, for every norm (Fig. 4.8)."""
    return [EntropySpec(env, "taas", 0.0, float(nsr), scope, norm, configs, samples, seed, horizon, bins)
            for norm in norms for nsr in nsrs]


def colored_specs(env: str, betas: Iterable[float], norms: Iterable[float], scope: str, configs: int, samples: int,
                  seed: int, horizon: int, bins: int | None = None) -> list[EntropySpec]:
    """Joint-space baseline plus colored noise of each exponent β, for every norm (docs/entropy.md § "Colored noise").

    :param horizon: the episode length of the colored noise (both scopes) and, globally, of the rollouts; the
        local joint baseline has none.
    :param bins: histogram cells (global scope only).
    """
    baseline_horizon = horizon if scope == "global" else None
    specs = []
    for norm in norms:
        specs.append(EntropySpec(env, "joint", None, None, scope, norm, configs, samples, seed, baseline_horizon, bins))
        specs += [EntropySpec(env, "colored", None, None, scope, norm, configs, samples, seed, horizon, bins,
                              beta=float(beta)) for beta in betas]
    return specs


def run_entropy(db: Database, specs: list[EntropySpec], force: bool = False,
                on_row: Callable[[EntropySpec, bool], None] | None = None
                ) -> list[tuple[EntropySpec, EntropyRow, bool]]:
    """Measure every spec (or reuse its stored row); each environment's robot is built once.

    :param on_row: called after each row with ``(spec, reused)`` (for progress display).
    :return: ``(spec, row, reused)`` per spec, in order.
    """
    robots: dict[str, Robot] = {}
    out = []
    for spec in specs:
        if spec.env not in robots:
            robots[spec.env] = robot_for_env(spec.env)
        rows, reused = run_cached(db, spec.to_config(), partial(_measured_rows, spec, robots[spec.env]),
                                  seed=spec.seed, force=force)
        out.append((spec, EntropyRow(**rows[0][1]), reused))
        if on_row:
            on_row(spec, reused)
    return out


def _measured_rows(spec: EntropySpec, robot: Robot) -> ResultRows:
    return [("entropy", measure(spec, robot).to_dict())]
