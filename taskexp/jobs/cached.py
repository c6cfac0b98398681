"""Run a job in this process, or reuse its stored result."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from taskexp.errors import TaskexpError
from taskexp.storage import Claim, Database
from taskexp.storage.lease import HEARTBEAT_SECONDS, Heartbeat
from taskexp.trainers import ResultRows

log = logging.getLogger("taskexp.jobs")


def run_cached(db: Database, config: dict, compute: Callable[[], ResultRows], seed: int | None = None,
               force: bool = False, poll_seconds: float = 1.0,
               heartbeat_seconds: float = HEARTBEAT_SECONDS, artifacts: bool = True) -> tuple[ResultRows, bool]:
    """Return the stored result rows of ``config`` or compute and store them.

    The job of ``config`` (a plain key has one job; a failed or interrupted one is reused) is
    claimed before ``compute`` runs, with a heartbeat while it runs. If another live process
    is computing the same configuration, this call waits for it and reuses its result; if that
    process dies, the job is claimed and computed here.

    :param config: the job's full configuration (must contain ``kind``); its hash is the key.
    :param compute: produces ``(result_kind, data)`` rows.
    :param force: compute again even if a finished job exists; the new job is the next
        attempt of the key and the old job is kept.
    :param poll_seconds: the longest pause between looks at a job another process is running
        (the pauses grow from 0.05 s).
    :param artifacts: store the artifacts rows carry (a trained policy); ``False`` drops them
        (:meth:`Database.finish_job`).
    :return: ``(rows, reused)``.
    """
    if force:
        job_id = db.start_job(config, seed=seed, force=True)
    else:
        pause = 0.0
        while True:
            job = db.ensure_job(config, seed)
            if job.status == "done":
                return [(result.kind, result.data) for result in job.results], True
            claim = db.claim_job(job.id)
            if claim is Claim.CLAIMED:
                job_id = job.id
                break
            if claim is Claim.HELD:
                if not pause:
                    log.warning("job %d (the same %s configuration) is running in pid %s on %s; waiting for it",
                                job.id, config["kind"], job.owner_pid, job.owner_host)
                pause = min(poll_seconds, max(0.05, 2 * pause))
                time.sleep(pause)
    with Heartbeat(db.heartbeat, [job_id], interval=heartbeat_seconds):
        try:
            rows = compute()
        except BaseException as exc:  # also Ctrl-C and SIGTERM: the job must not stay "running"
            try:
                db.fail_job(job_id, f"{type(exc).__name__}: {exc}")
            except TaskexpError as store_error:  # keep the original exception; the owner check reclaims the job
                log.warning("job %d could not be marked failed: %s", job_id, store_error)
            raise
    db.finish_job(job_id, rows, artifacts=artifacts)
    return rows, False
