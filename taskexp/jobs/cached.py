"""Run a job in this process, or reuse its stored result."""

from __future__ import annotations

from typing import Callable

from taskexp.storage import Database
from taskexp.storage.provenance import config_key

ResultRows = list[tuple[str, dict]]


def run_cached(db: Database, config: dict, compute: Callable[[], ResultRows], seed: int | None = None,
               force: bool = False) -> tuple[ResultRows, bool]:
    """Return the stored result rows of ``config`` or compute and store them.

    :param config: the job's full configuration (must contain ``kind``); its hash is the key.
    :param compute: produces ``(result_kind, data)`` rows.
    :param force: compute again even if a finished job exists; the old job is kept.
    :return: ``(rows, reused)``.
    """
    if not force:
        job = db.find_done(config_key(config))
        if job is not None:
            return [(result.kind, result.data) for result in job.results], True
    job_id = db.start_job(config, seed=seed)
    try:
        rows = compute()
    except BaseException as exc:  # also Ctrl-C: the job must not stay "running"
        db.fail_job(job_id, f"{type(exc).__name__}: {exc}")
        raise
    db.finish_job(job_id, rows)
    return rows, False
