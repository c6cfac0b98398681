"""The thesis' own result tables A.1–A.6, shipped with the package.

Source: appendix A.2 of the thesis "Task Space Exploration in Robot Reinforcement Learning"
(Tables A.1–A.6), transcribed into ``taskexp/data/thesis_tables.csv`` (copied from the
project's ``shared/reference/thesis_tables.csv``). Columns: table, env, metric
(performance, success, action_norm), std, nsr (percent), value, ci95 (empty for success,
which is a fraction of 25 trials).
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

import pandas as pd

from taskexp.envs import ENVIRONMENTS

THESIS_TRIALS = 25
"""Trials per cell of the thesis' tables: "we accumulate the data of 25 randomly initialized trials" (§4.6.3, L833)."""


@lru_cache(maxsize=1)
def thesis_tables() -> pd.DataFrame:
    with resources.files("taskexp.data").joinpath("thesis_tables.csv").open() as handle:
        return pd.read_csv(handle)


def thesis_task(env: str) -> str:
    """The thesis' name of the task ``env`` is a version of (:attr:`EnvSpec.task`; ``env`` itself if unknown)."""
    return ENVIRONMENTS[env].task if env in ENVIRONMENTS else env


def thesis_cells(env: str, metric: str) -> set[tuple[float, float]]:
    """The ``(std, nsr)`` cells the thesis reports for ``env`` and ``metric`` (empty: no such table)."""
    frame = thesis_tables()
    rows = frame[(frame.env == thesis_task(env)) & (frame.metric == metric)]
    return {(float(std), float(nsr)) for std, nsr in zip(rows["std"], rows["nsr"], strict=True)}


def thesis_stds(env: str) -> list[float]:
    """The thesis' Std grid for ``env``, descending (empty where it reports none)."""
    return sorted({std for std, _ in thesis_cells(env, "performance")}, reverse=True)


def thesis_value(env: str, metric: str, std: float | None, nsr: float | None) -> tuple[float, float] | None:
    """``(value, ci95)`` of a thesis cell, or ``None`` where the thesis has no such cell."""
    if std is None or nsr is None:
        return None
    frame = thesis_tables()
    rows = frame[(frame.env == thesis_task(env)) & (frame.metric == metric) & (frame["std"].sub(std).abs() < 1e-9)
                 & (frame.nsr.sub(nsr).abs() < 1e-9)]
    if rows.empty:
        return None
    row = rows.iloc[0]
    return float(row.value), float(row.ci95) if pd.notna(row.ci95) else float("nan")


def thesis_scale(env: str, metric: str) -> float:
    """The largest value the thesis reports for ``env`` and ``metric`` (the task's best performance, the
    scale of its performance margin; :func:`taskexp.reporting.verdicts.margin`); NaN where it reports none."""
    frame = thesis_tables()
    values = frame[(frame.env == thesis_task(env)) & (frame.metric == metric)]["value"]
    return float(values.abs().max()) if len(values) else float("nan")
