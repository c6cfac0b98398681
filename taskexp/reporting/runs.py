"""Finished training runs of one environment, pooled into report cells.

A report cell (one method at one Std / NSR / bias initialisation) pools only runs whose full
stored configuration is the same except the seed: a *run group*. Where the database holds
several groups for one cell (other steps, power, trainer, hyperparameters, ...), one is shown,
by this rule: **the most seeds, then the most steps, then the newest** (highest job id). The
filters ``steps``, ``power`` and ``trainer`` narrow the choice first. Every report says which
group it shows where there was a choice (:attr:`Selection.notes`).

Learning curves are read in both stored layouts: one ``curve`` / ``train_curve`` row of arrays
per run (schema 2) and one row per point (schema 1's ``curve`` rows).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import Cell
from taskexp.storage import Database

SCHEMA1_DEFAULTS = {"trainer": "sb3", "bias_init": None}
"""Meaning of run-configuration keys that schema-1 databases lack (as ``RunConfig.from_config`` reads them)."""

METRICS = ("mean_return", "performance", "success", "rms_action_norm")
RUN_COLUMNS = ["job_id", "database", "cell", "group", "config", "method", "std", "nsr", "power", "bias_init",
               "trainer", "steps", "seed", *METRICS]
CURVE_KINDS = ("curve", "train_curve")


def normalised_config(config: dict) -> dict:
    """A stored ``train`` configuration with keys of later schema versions filled in."""
    return {**SCHEMA1_DEFAULTS, **{k: v for k, v in config.items() if k != "kind"}}


def _flat(config: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in config.items():
        if isinstance(value, dict):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


def load_runs(db: Database, env: str, mode: str = "stochastic") -> pd.DataFrame:
    """One row per finished training run of ``env`` (the newest job per configuration key; an arm's runs
    under its env id, ``reach[panda]``: :func:`run_env`).

    Columns: ``job_id`` and ``database`` (the :attr:`Database.url`; job ids are numbered per
    database), ``cell`` (:class:`Cell`), ``group`` (the configuration without the
    seed, as canonical JSON), ``method``, ``std``, ``nsr``, ``power``, ``bias_init``, ``trainer``,
    ``steps``, ``seed`` and the ``mode`` evaluation's metrics (:data:`METRICS`).
    """
    records = []
    for job, result in db.latest_results("train", "eval"):
        if run_env(job.config) != env or result.data.get("mode") != mode:
            continue
        config = normalised_config(job.config)
        cell = Cell.of_config(config)
        group = json.dumps({k: v for k, v in config.items() if k != "seed"}, sort_keys=True, default=str)
        records.append({"job_id": job.id, "database": db.url, "cell": cell, "group": group, "config": config,
                        **{k: config.get(k) for k in ("method", "std", "nsr", "power", "bias_init", "trainer",
                                                      "steps", "seed")},
                        **{k: result.data.get(k) for k in METRICS}})
    return pd.DataFrame(records, columns=RUN_COLUMNS)


def run_env(config: dict) -> str | None:
    """The environment a stored run ran on: its ``env``, with its robot the env id ``reach[panda]``
    (:func:`taskexp.envs.env_id`; runs of different arms are reported apart)."""
    env, robot, ee_link = config.get("env"), config.get("robot"), config.get("ee_link")
    if robot is None:
        return env
    return f"{env}[{robot}{'' if ee_link is None else '|' + ee_link}]"


def _rows_by_cell(runs: pd.DataFrame) -> dict[Cell, np.ndarray]:
    """Positions of each cell's rows in ``runs``."""
    rows: dict[Cell, list[int]] = {}
    for position, cell in enumerate(runs["cell"]):
        rows.setdefault(cell, []).append(position)
    return {cell: np.array(positions) for cell, positions in rows.items()}


def bias_init_rank(bias_init: str | None) -> int:
    """Sort key of TSB's bias initialisations in the thesis' order (well-informed, shifted, wide; none first)."""
    from taskexp.methods.bias_init import BIAS_INITS

    return -1 if bias_init is None else BIAS_INITS.index(bias_init) if bias_init in BIAS_INITS else len(BIAS_INITS)


def cell_order(cell: Cell) -> tuple:
    """Sort key of cells: by method, then Std descending, NSR ascending, bias initialisation (thesis order), the
    other options by value."""
    return (cell.method, -(cell.std or 0.0), -1.0 if cell.nsr is None else cell.nsr, bias_init_rank(cell.bias_init),
            cell.option_key, cell.physics or "")


@dataclass
class Selection:
    """The runs a report shows: one run group per cell, and notes on the choices made."""

    runs: pd.DataFrame
    notes: list[str] = field(default_factory=list)

    @cached_property
    def _rows(self) -> dict[Cell, np.ndarray]:
        return _rows_by_cell(self.runs)

    @property
    def cells(self) -> list[Cell]:
        return sorted(self._rows, key=cell_order)

    def values(self, cell: Cell, column: str) -> np.ndarray:
        """The metric ``column`` of the cell's runs (one per seed), as floats."""
        rows = self._rows.get(cell)
        if rows is None:
            return np.empty(0)
        return self.runs[column].to_numpy()[rows].astype(float)

    def matching(self, predicate) -> list[Cell]:
        return [cell for cell in self.cells if predicate(cell)]


def _describe(config: dict, keys: list[str]) -> str:
    flat = _flat(config)
    return ", ".join(f"{key}={flat.get(key)}" for key in keys) or "identical settings"


def select_runs(runs: pd.DataFrame, steps: int | None = None, power: float | None = None,
                trainer: str | None = None) -> Selection:
    """Apply the filters, then choose one run group per cell (module docstring: most seeds, then
    most steps, then newest). ``power`` only filters runs of methods that have a power."""
    if steps is not None:
        runs = runs[runs["steps"] == steps]
    if power is not None:
        runs = runs[[p is None or (isinstance(p, float) and math.isnan(p)) or math.isclose(p, power, abs_tol=1e-9)
                     for p in runs["power"]]]
    if trainer is not None:
        runs = runs[runs["trainer"] == trainer]
    chosen, notes = [], []
    rows_by_cell = _rows_by_cell(runs)
    for cell in sorted(rows_by_cell, key=cell_order):
        at_cell = runs.iloc[rows_by_cell[cell]]
        groups = (at_cell.groupby("group").agg(seeds=("seed", "nunique"), steps=("steps", "max"),
                                               newest=("job_id", "max"))
                  .sort_values(["seeds", "steps", "newest"], ascending=False))
        best = groups.index[0]
        chosen.append(at_cell[at_cell["group"] == best])
        if len(groups) > 1:
            configs = {group: at_cell.loc[at_cell["group"] == group, "config"].iloc[0] for group in groups.index}
            flats = [_flat({k: v for k, v in c.items() if k != "seed"}) for c in configs.values()]
            differing = sorted(k for k in set().union(*flats) if len({json.dumps(f.get(k)) for f in flats}) > 1)
            others = "; ".join(f"{_describe(configs[g], differing)} [{groups.loc[g, 'seeds']} seeds]"
                               for g in groups.index[1:])
            notes.append(f"{cell.label}: {len(groups)} run groups; shown {_describe(configs[best], differing)} "
                         f"[{groups.loc[best, 'seeds']} seeds]; not shown: {others}")
    if notes:
        notes.insert(0, "Cells pool runs whose configuration differs only in the seed. Where a cell has several "
                        "such groups the one with the most seeds (then the most steps, then the newest) is shown; "
                        "--steps, --power and --trainer choose another.")
    selected = pd.concat(chosen) if chosen else runs.iloc[:0]
    return Selection(selected.reset_index(drop=True), notes)


def load_selection(db: Database, env: str, mode: str = "stochastic", steps: int | None = None,
                   power: float | None = None, trainer: str | None = None) -> Selection:
    """:func:`load_runs` then :func:`select_runs`; a one-line error where no run is left."""
    runs = load_runs(db, env, mode)
    if runs.empty:
        raise TaskexpError(f"no finished training runs for {env} in {db.url}; run `taskexp sweep --env {env} ...` "
                           f"first")
    selection = select_runs(runs, steps, power, trainer)
    if selection.runs.empty:
        raise TaskexpError(f"no finished training runs for {env} match --steps/--power/--trainer")
    return selection


def curve_points(db: Database, kind: str = "curve") -> pd.DataFrame:
    """Every stored learning-curve point of ``kind`` (``curve``: periodic evaluation; ``train_curve``:
    the training episodes of every update): columns ``job_id``, ``step`` and the metrics stored.

    Reads one row of arrays per run (schema 2) as well as one row per point (schema 1).
    """
    if kind not in CURVE_KINDS:
        raise TaskexpError(f"unknown curve kind {kind!r}; choose one of: {', '.join(CURVE_KINDS)}")
    frames = []
    for job, result in db.latest_results("train", kind):
        data = result.data
        columns = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in data.items()
                   if k in ("step", *METRICS) and v is not None}
        if "step" not in columns:
            continue
        count = columns["step"].size
        columns = {k: v for k, v in columns.items() if v.size == count}
        frames.append(pd.DataFrame({"job_id": np.full(count, job.id), **columns}))
    if not frames:
        return pd.DataFrame(columns=["job_id", "step"])
    return pd.concat(frames, ignore_index=True)


def selection_curves(db: Database, selection: Selection, kind: str = "curve") -> pd.DataFrame:
    """The curve points of the selected runs stored in ``db``, with their ``cell`` and ``seed``.

    Job ids are numbered per database, so only the selected runs that come from ``db`` (their
    ``database`` column) are matched; a selection pooled from several databases takes one call per
    database.
    """
    points = curve_points(db, kind)
    runs = selection.runs[selection.runs["database"] == db.url]
    return points.merge(runs[["job_id", "cell", "seed", "steps"]], on="job_id", how="inner")
