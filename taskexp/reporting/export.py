"""Tidy tables of a results database for pandas and other tools (``taskexp export``).

* ``runs``: one row per finished training job (every attempt; ``latest`` marks the newest finished job of
  its key, the one reports use): ``job_id, key, attempt, latest, finished_at, git_commit``, the stored
  configuration flattened (``hyperparameters.batch_size``, ...; ``kind``, ``gamma`` and ``horizon`` kept as
  stored), the final evaluation's metrics per mode (``stochastic.success``, ``deterministic.performance``,
  ...), the summary (``summary.steps``, ``summary.wall_s``, ``summary.steps_per_s``, ``summary.trainer``)
  and the stored policy (``policy.sha256``, ``policy.bytes``, ``policy.format``; empty for runs stored
  without one).
* ``metrics`` (long): ``job_id, job_kind, run_job_id, mode, episodes, metric, value`` for the final
  evaluations of training jobs (``job_kind`` ``train``, ``run_job_id`` = ``job_id``) and the evaluations
  of ``taskexp evaluate`` (``evaluate``, ``run_job_id`` the training job); ``success`` as 0/1.
* ``curves`` (long): ``job_id, curve, step, metric, value`` for every point of the periodic evaluation
  (``curve``: ``mean_return, performance, success, rms_action_norm``) and the training episodes
  (``train_curve``: ``mean_return, performance``).

CSV needs nothing beyond pandas; Parquet needs ``pyarrow``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.storage import Database, Job

FORMATS = ("csv", "parquet")
TABLES = ("runs", "metrics", "curves")
METRICS = ("mean_return", "performance", "success", "rms_action_norm")
MODES = ("stochastic", "deterministic")
CURVE_KINDS = ("curve", "train_curve")
SUMMARY_FIELDS = ("steps", "wall_s", "steps_per_s", "trainer", "group_size")
METRIC_COLUMNS = ["job_id", "job_kind", "run_job_id", "mode", "episodes", "metric", "value"]
CURVE_COLUMNS = ["job_id", "curve", "step", "metric", "value"]


def check_format(format: str) -> None:
    """Refuse an unknown format, or Parquet without pyarrow (one line naming the package)."""
    if format not in FORMATS:
        raise TaskexpError(f"--format must be one of {', '.join(FORMATS)}, got {format!r}")
    if format == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise TaskexpError("--format parquet needs the pyarrow package, which is not installed "
                           "(pip install pyarrow); --format csv needs nothing more")


def _flat(values: dict, prefix: str = "") -> dict:
    flat: dict = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat.update(_flat(value, f"{prefix}{key}."))
        elif isinstance(value, (list, tuple)):
            flat[prefix + key] = str(list(value))
        else:
            flat[prefix + key] = value
    return flat


def _number(value) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool):
        return float(value)
    return float(value) if isinstance(value, (int, float)) else None


def _finished(db: Database, kind: str) -> list[Job]:
    from sqlalchemy import select
    from sqlalchemy.orm import selectinload

    query = (select(Job).options(selectinload(Job.results)).where(Job.kind == kind, Job.status == "done")
             .order_by(Job.id))
    with db.session() as session:
        return list(session.scalars(query))


def tables(db: Database) -> dict[str, pd.DataFrame]:
    """The ``runs``, ``metrics`` and ``curves`` tables of ``db``."""
    runs, metrics, curves = [], [], []
    trained = _finished(db, "train")
    newest = {job.key: job.id for job in trained}  # ids grow: the last one per key is the newest
    for job in trained:
        record: dict = {"job_id": job.id, "key": job.key, "attempt": job.attempt, "latest": newest[job.key] == job.id,
                        "finished_at": job.finished_at, "git_commit": job.git_commit, **_flat(job.config)}
        for result in job.results:
            record.update(_run_columns(result.kind, result.data))
            if result.kind == "eval" and result.data.get("mode") in MODES:
                metrics += _metric_rows(job.id, "train", job.id, result.data)
            elif result.kind in CURVE_KINDS:
                curves += _curve_rows(job.id, result.kind, result.data)
        runs.append(record)
    for job in _finished(db, "evaluate"):
        run_job_id = next((result.data.get("job") for result in job.results if result.kind == "summary"),
                          newest.get(str(job.config.get("job"))))
        for result in job.results:
            if result.kind == "eval":
                metrics += _metric_rows(job.id, "evaluate", run_job_id, result.data)
    frame = pd.DataFrame(runs)
    if frame.empty:
        frame = pd.DataFrame(columns=["job_id", "key", "attempt", "latest"])
    return {"runs": frame, "metrics": pd.DataFrame(metrics, columns=METRIC_COLUMNS),
            "curves": pd.DataFrame(curves, columns=CURVE_COLUMNS)}


def _run_columns(kind: str, data: dict) -> dict:
    """The ``runs`` columns a result row of a training job gives."""
    if kind == "eval" and data.get("mode") in MODES:
        return {f"{data['mode']}.{metric}": data.get(metric) for metric in ("episodes", *METRICS)}
    if kind == "summary":
        return {f"summary.{name}": data.get(name) for name in SUMMARY_FIELDS}
    if kind == "policy":
        return {f"policy.{name}": data.get(name) for name in ("sha256", "bytes", "format")}
    return {}


def _metric_rows(job_id: int, job_kind: str, run_job_id, data: dict) -> list[dict]:
    return [{"job_id": job_id, "job_kind": job_kind, "run_job_id": run_job_id, "mode": data.get("mode"),
             "episodes": data.get("episodes"), "metric": metric, "value": _number(data.get(metric))}
            for metric in METRICS if metric in data]


def _curve_rows(job_id: int, kind: str, data: dict) -> list[dict]:
    steps = data.get("step")
    if not isinstance(steps, list):  # a schema-1 point row: one point
        steps, data = [steps], {key: [value] for key, value in data.items()}
    rows = []
    for metric, values in data.items():
        if metric in ("step", "episodes", "mode") or not isinstance(values, list) or len(values) != len(steps):
            continue
        rows += [{"job_id": job_id, "curve": kind, "step": step, "metric": metric, "value": _number(value)}
                 for step, value in zip(steps, values, strict=True) if _number(value) is not None or value is None]
    return rows


def export(db: Database, format: str, out: Path) -> dict[str, tuple[Path, int]]:
    """Write :func:`tables` to ``out/<table>.<format>``; per table its path and row count."""
    check_format(format)
    frames = tables(db)
    if out.exists() and not out.is_dir():
        raise TaskexpError(f"--out {out} is a file; name a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = {}
        for name, frame in frames.items():
            path = out / f"{name}.{format}"
            if format == "csv":
                frame.to_csv(path, index=False)
            else:
                frame.to_parquet(path, index=False)
            written[name] = (path, len(frame))
    except OSError as exc:
        raise TaskexpError(f"cannot write to {out}: {exc.strerror or exc}") from None
    return written
