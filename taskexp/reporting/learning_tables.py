"""Success, performance and action-norm tables in the thesis' layout (Tables 4.1–4.3, A.1–A.6).

Rows are the initial Std (descending), columns the NSR (and a ``PPO`` column for runs of
stock SB3 PPO). Each cell aggregates the seeds of that (Std, NSR):

* success: the percentage of seeds whose evaluation was successful (mean return ≥ 100);
* performance and action norm: the mean over seeds with a 95 % Student-t confidence
  interval over seeds, ``82.8 (± 10.4)``.

The number of seeds is shown in every cell as ``[n]``; a missing cell is ``–``. With
``compare=True`` each column is followed by the thesis' value for the same cell.
"""

from __future__ import annotations

import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.exploration.gaussian import mean_and_ci95
from taskexp.reporting.thesis import thesis_value
from taskexp.storage import Database

METRICS = {"success": "success", "performance": "performance", "action-norm": "rms_action_norm"}
THESIS_METRIC = {"success": "success", "performance": "performance", "action-norm": "action_norm"}
TITLES = {"success": "success rate", "performance": "average performance (cumulative discounted reward)",
          "action-norm": "root mean squared action norm"}


def run_metrics(db: Database, env: str, mode: str = "stochastic") -> pd.DataFrame:
    """One row per finished training run of ``env``: method, std, nsr, seed and its evaluation metrics."""
    records = []
    for job, result in db.latest_results("train", "eval"):
        config = job.config
        if config["env"] != env or result.data["mode"] != mode:
            continue
        records.append({"method": config["method"], "std": config["std"], "nsr": config["nsr"],
                        "power": config["power"], "seed": config["seed"], "steps": config["steps"], **result.data})
    return pd.DataFrame(records)


def _format_cell(table: str, values: pd.Series) -> str:
    if values.empty:
        return "–"
    if table == "success":
        return f"{100 * values.astype(float).mean():.0f} % [{len(values)}]"
    mean, ci = mean_and_ci95(values.to_numpy(dtype=float))
    digits = 1 if table == "performance" else 2
    interval = "" if len(values) < 2 else f" (± {ci:.{digits}f})"
    return f"{mean:.{digits}f}{interval} [{len(values)}]"


def _format_thesis(table: str, cell: tuple[float, float] | None) -> str:
    if cell is None:
        return "–"
    value, ci = cell
    if table == "success":
        return f"{100 * value:.0f} %"
    digits = 1 if table == "performance" else 2
    return f"{value:.{digits}f} (± {ci:.{digits}f})"


def learning_table(metrics: pd.DataFrame, table: str, env: str, compare: bool = False) -> pd.DataFrame:
    """Build the display table ``table`` (success, performance or action-norm) from :func:`run_metrics`."""
    if table not in METRICS:
        raise TaskexpError(f"unknown table {table!r}; choose one of: entropy, {', '.join(METRICS)}")
    if metrics.empty:
        raise TaskexpError(f"no finished training runs for {env}; run `taskexp sweep --env {env} ...` first")
    column = METRICS[table]
    taas = metrics[metrics.method == "taas"]
    nsrs = sorted(taas.nsr.dropna().unique())
    has_ppo = (metrics.method == "ppo").any()
    rows = []
    for std in sorted(metrics["std"].unique(), reverse=True):
        row = {"Std / NSR": f"{std:g}"}
        for nsr in nsrs:
            cell = taas[(taas["std"] == std) & (taas.nsr == nsr)][column]
            row[f"{nsr:g} %"] = _format_cell(table, cell)
            if compare:
                row[f"{nsr:g} % thesis"] = _format_thesis(table, thesis_value(env, THESIS_METRIC[table], std, nsr))
        if has_ppo:
            row["PPO"] = _format_cell(table, metrics[(metrics.method == "ppo") & (metrics["std"] == std)][column])
        rows.append(row)
    return pd.DataFrame(rows)


def table_title(table: str, env: str, mode: str) -> str:
    return (f"{env}: {TITLES[table]} ({mode} evaluation; [n] = seeds; ± = 95 % Student-t interval over seeds)")


def learning_curves(db: Database, env: str) -> pd.DataFrame:
    """All stored learning-curve points of ``env``: method, std, nsr, seed, step and the metrics."""
    from taskexp.storage.migrations import curve_points

    records = []
    for job, result in db.latest_results("train", "curve", env=env):
        config = job.config
        records += [{"method": config["method"], "std": config["std"], "nsr": config["nsr"], "seed": config["seed"],
                     **point} for point in curve_points(result.data)]  # schema 2: one row of arrays per run
    return pd.DataFrame(records)
