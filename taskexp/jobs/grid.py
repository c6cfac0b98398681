"""Grids of learning runs: methods × Stds × method options × seeds → run configurations."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from taskexp.agents.config import RunConfig
from taskexp.errors import TaskexpError
from taskexp.methods import OPTION_FIELDS, Method, get_method
from taskexp.storage.provenance import config_key

#: Largest grid a sweep expands without being told (``--yes``): 7 Stds × 5 NSRs × 25 seeds × 4 methods.
MAX_GRID_RUNS = 5_000


def expand_grid(env: str, methods: Sequence[str | Method] | str, stds: Iterable[float], seeds: Iterable[int],
                steps: int, options: Mapping[str, Sequence[Any] | None] | None = None,
                max_runs: int | None = MAX_GRID_RUNS, **run_options) -> list[RunConfig]:
    """One :class:`RunConfig` per (method, Std, option values, seed), in that nesting order, without repeats.

    :param methods: method names (or a comma list).
    :param options: values per method option (``nsr``, ``power``, ``bias_init``); ``None`` or a
        missing entry means the method's default. Each method takes the product of the options
        it uses; an option given that none of the methods uses is an error.
    :param max_runs: refuse grids with more runs (``None``: no limit).
    :param run_options: further :class:`RunConfig` fields (``trainer``, ``hyperparameters``, ...).
    """
    chosen = [get_method(m) if isinstance(m, str) else m
              for m in (methods.split(",") if isinstance(methods, str) else methods)]
    given = {name: values for name, values in (options or {}).items() if values is not None}
    for name in given:
        if name not in OPTION_FIELDS:
            raise TaskexpError(f"unknown method option {name!r}")
        if not any(name in method.options for method in chosen):
            users = [m.name for m in _all_methods() if name in m.options]
            raise TaskexpError(f"{name} does not apply to method {', '.join(m.name for m in chosen)} "
                               f"(only to {', '.join(users) or 'no method'})")
    stds, seeds = list(stds), list(seeds)
    count = sum(len(stds) * len(seeds) * _product_size(method, given) for method in chosen)
    if max_runs is not None and count > max_runs:
        raise TaskexpError(f"the grid has {count:,} runs, more than {max_runs:,}; narrow it or confirm with --yes")
    configs = []
    for method in chosen:
        names = [name for name in method.options if name in given]
        for std, values, seed in itertools.product(stds, itertools.product(*(given[n] for n in names)), seeds):
            chosen_options = dict(zip(names, values, strict=True))
            configs.append(RunConfig(env, method.name, std, seed, steps, **chosen_options, **run_options))
    unique = {config_key(c.to_config()): c for c in configs}
    return list(unique.values())


def _product_size(method: Method, options: dict[str, Sequence[Any]]) -> int:
    size = 1
    for name in method.options:
        size *= len(options.get(name, [None]))
    return size


def _all_methods() -> list[Method]:
    from taskexp.methods import METHODS

    return list(METHODS.values())


__all__ = ["MAX_GRID_RUNS", "expand_grid"]
