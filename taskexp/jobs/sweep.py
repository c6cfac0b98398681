"""Sweeps: expand a grid into run configurations, plan what is missing, run it resumably.

Job identity is the hash of the full run configuration (:func:`config_key`), so a sweep
run again finds its finished jobs and runs only what is missing, failed or was
interrupted. The coordinating process is the only writer of the database, and it commits
each job the moment its outcome arrives.

Several sweeps may share one database, with the same or overlapping grids. Each job is
*claimed* before it runs (:meth:`Database.claim_job`), so it runs in one process only. A
sweep that meets a job another live process is running waits for it (it goes on with its
other jobs meanwhile) and counts it when that process has finished it; if that process dies,
the job is claimed and run here. So every sweep ends with the state of its whole grid.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime

from taskexp.errors import TaskexpError
from taskexp.jobs.executor import Executor, JobOutcome
from taskexp.storage import Claim, Database
from taskexp.storage.database import now
from taskexp.storage.errors import DatabaseLockedError, JobStateError, UnstoredResultsError
from taskexp.storage.lease import HEARTBEAT_SECONDS, Heartbeat
from taskexp.storage.provenance import config_key

log = logging.getLogger("taskexp.sweep")


@dataclass
class Plan:
    """What a sweep still has to do."""

    total: int
    done: int
    todo: list[tuple[int, dict]] = field(default_factory=list)  # (job id, config)
    planned_at: datetime = field(default_factory=now)  # jobs that fail after this are not retried by this sweep


def plan_sweep(db: Database, configs: list[dict], record: bool = True) -> Plan:
    """Match job configurations (``RunConfig.to_config()`` dicts) against stored jobs.

    Finished jobs are skipped; an unfinished job of the same key (pending, failed, or
    running) is reused; otherwise a pending job is recorded with ``INSERT … ON CONFLICT DO
    NOTHING`` (unless ``record`` is false, as for ``--dry-run``, which writes nothing: jobs
    not yet recorded get the id -1).
    """
    planned_at = now()
    keyed = list({config_key(config): config for config in configs}.items())
    jobs = db.ensure_jobs([config for _, config in keyed]) if record else db.current_jobs(k for k, _ in keyed)
    plan = Plan(total=len(keyed), done=0, planned_at=planned_at)
    for key, config in keyed:
        job = jobs.get(key)
        if job is not None and job.status == "done":
            plan.done += 1
        else:
            plan.todo.append((job.id if job is not None else -1, config))
    return plan


@dataclass
class SweepStatus:
    """Live counters of a running sweep (what the progress display shows)."""

    total: int
    done: int
    failed: int = 0
    running: set[int] = field(default_factory=set)
    waiting: set[int] = field(default_factory=set)  # jobs another live process is running
    elsewhere: int = 0  # jobs of this sweep that another process finished (or failed) meanwhile
    finished_steps: int = 0  # environment steps of jobs finished in this session
    running_steps: int = 0  # environment steps reported so far by running jobs
    started: float = field(default_factory=time.perf_counter)

    @property
    def steps(self) -> int:
        return self.finished_steps + self.running_steps

    @property
    def steps_per_second(self) -> float:
        return self.steps / max(time.perf_counter() - self.started, 1e-9)


class _SweepRun:
    """One run of :func:`run_sweep`: the queue, the tasks in flight, jobs waited for, results not yet stored."""

    def __init__(self, db: Database, plan: Plan, executor: Executor, heartbeat: Heartbeat, artifacts: bool = True):
        self.db, self.plan, self.executor, self.heartbeat = db, plan, executor, heartbeat
        self.artifacts = artifacts  # store the trained policies the outcomes carry (else drop them)
        self.status = SweepStatus(total=plan.total, done=plan.done)
        self.queue: deque[list[tuple[int, dict]]] = deque(plan_tasks(plan.todo, executor.capacity))
        self.configs = dict(plan.todo)
        self.tasks: list[set[int]] = []  # job ids of each task in flight
        self.unstored: list[JobOutcome] = []
        self.next_recheck = 0.0

    @property
    def busy(self) -> bool:
        return bool(self.queue or self.tasks or self.status.waiting or self.unstored)

    def fill(self) -> None:
        """Claim the jobs of the next tasks and submit what was claimed while the executor has room.

        A task's jobs are claimed one by one; those another process holds or has settled are
        left out of it (waited for or counted), the rest run together.
        """
        while self.queue and len(self.tasks) < self.executor.capacity:
            claimed = []
            for job_id, config in self.queue.popleft():
                claim = self.db.claim_job(job_id, failed_before=self.plan.planned_at)
                if claim is Claim.CLAIMED:
                    claimed.append((job_id, config))
                    self.status.running.add(job_id)
                    self.heartbeat.add(job_id)
                else:
                    self._settle(job_id, claim)
            if claimed:
                self.tasks.append({job_id for job_id, _ in claimed})
                self.executor.submit(claimed)

    def _settle(self, job_id: int, claim: Claim) -> None:
        """Count a job this process could not claim (done or failed elsewhere), or wait for it (held)."""
        if claim is Claim.HELD:
            self.status.waiting.add(job_id)
            return
        self.status.waiting.discard(job_id)
        self.status.elsewhere += 1
        if claim is Claim.DONE:
            self.status.done += 1
        else:
            self.status.failed += 1

    def collect(self, timeout: float) -> None:
        for outcome in self.executor.wait(timeout):
            self.status.running.discard(outcome.job_id)
            self.heartbeat.discard(outcome.job_id)
            for task in self.tasks:
                task.discard(outcome.job_id)
            self.tasks = [task for task in self.tasks if task]
            if not self.store(outcome):
                self.unstored.append(outcome)

    def store(self, outcome: JobOutcome) -> bool:
        """Commit an outcome; ``False`` if the database stayed locked (the outcome is kept for a retry)."""
        try:
            if outcome.error is None:
                self.db.finish_job(outcome.job_id, outcome.rows or [], artifacts=self.artifacts)
                self.status.finished_steps += self.configs[outcome.job_id].get("steps", 0)
                self.status.done += 1
            else:
                self.db.fail_job(outcome.job_id, outcome.error)
                self.status.failed += 1
        except DatabaseLockedError as exc:
            log.warning("job %d finished but could not be stored yet (%s); retrying", outcome.job_id, exc)
            return False
        except JobStateError as exc:  # another process finished it first: its result stands
            log.warning("%s", exc)
            self.status.done += 1
            self.status.elsewhere += 1
        except TaskexpError as exc:  # any other database error: fail loudly, naming the job
            raise TaskexpError(f"the outcome of job {outcome.job_id} "
                               f"({_describe_config(self.configs[outcome.job_id])}) was not stored: {exc}") from None
        return True

    def retry_unstored(self) -> None:
        self.unstored = [outcome for outcome in self.unstored if not self.store(outcome)]

    def recheck_waiting(self, every: float) -> None:
        """Look again at jobs held by other processes: count them when settled, claim them when orphaned."""
        if not self.status.waiting or time.monotonic() < self.next_recheck:
            return
        self.next_recheck = time.monotonic() + every
        for job_id, job in self.db.job_states(self.status.waiting).items():
            if job.status == "done":
                self._settle(job_id, Claim.DONE)
            elif job.status == "failed" and job.finished_at is not None and job.finished_at > self.plan.planned_at:
                self._settle(job_id, Claim.FAILED)
            elif job.status != "running" or self.db.is_stale(job):
                self.status.waiting.discard(job_id)
                self.queue.appendleft([(job_id, self.configs[job_id])])

    def give_up_unstored(self) -> None:
        if self.unstored:
            names = ", ".join(f"job {o.job_id} ({_describe_config(self.configs[o.job_id])})" for o in self.unstored)
            raise UnstoredResultsError(f"results of {names} could not be stored in {self.db.url} (the database "
                                       "stayed locked); they stay claimed and run again on the next sweep")

    def interrupted(self) -> None:
        """Stop the workers and put this process' running jobs back to pending."""
        self.executor.shutdown(kill=True)
        for job_id in self.status.running:
            try:
                self.db.requeue_job(job_id, "interrupted")
            except Exception as exc:  # the owner check reclaims it later anyway
                log.warning("job %d stays running (owner gone) until reclaimed: %s", job_id, exc)


def plan_tasks(todo: list[tuple[int, dict]], workers: int) -> list[list[tuple[int, dict]]]:
    """The executor tasks of a sweep's pending jobs: the train jobs of each trainer as its
    :meth:`~taskexp.trainers.registry.Trainer.plan` cuts them (the batched trainer's in groups that share one
    network, sized for ``workers``), every other job a task of its own; the largest tasks first, else in
    plan order."""
    from taskexp.trainers.registry import get_trainer

    position = {id(job): index for index, job in enumerate(todo)}
    by_trainer: dict[str, list[tuple[int, dict]]] = {}
    tasks: list[list[tuple[int, dict]]] = []
    for job in todo:
        if job[1].get("kind") == "train":
            by_trainer.setdefault(get_trainer(job[1].get("trainer")).name, []).append(job)
        else:
            tasks.append([job])
    for name, jobs in by_trainer.items():
        tasks += get_trainer(name).plan(jobs, workers)
    return sorted(tasks, key=lambda task: (-len(task), position[id(task[0])]))


def _describe_config(config: dict) -> str:
    return " ".join(f"{name} {config[name]}" for name in ("env", "method", "std", "nsr", "seed", "x")
                    if config.get(name) is not None)


def run_sweep(db: Database, plan: Plan, executor: Executor,
              on_update: Callable[[SweepStatus], None] | None = None, poll_seconds: float = 0.5,
              recheck_seconds: float = 2.0, heartbeat_seconds: float = HEARTBEAT_SECONDS,
              artifacts: bool = True) -> SweepStatus:
    """Run the planned jobs on ``executor``; commit each outcome as it arrives.

    Jobs are claimed one by one before they are submitted; a job running in another live
    process is waited for (rechecked every ``recheck_seconds``) and counted when it is done,
    or run here if its owner dies. This process' running jobs get a heartbeat every
    ``heartbeat_seconds``. A result the database refuses because it stayed locked is kept
    and stored at the next chance; if it still cannot be stored at the end,
    :class:`UnstoredResultsError` names the job. ``artifacts``: store the trained policies the outcomes
    carry in the database's artifact store (``False``, ``--no-save-policy``: drop them).

    On Ctrl-C (KeyboardInterrupt), SIGTERM (see :mod:`taskexp.cli.main`) or any error the
    workers are stopped, the interrupted jobs are put back to ``pending`` and the exception
    propagates: every finished job is already committed.
    """
    with Heartbeat(db.heartbeat, interval=heartbeat_seconds) as heartbeat:
        run = _SweepRun(db, plan, executor, heartbeat, artifacts)
        status = run.status
        try:
            while run.busy:
                run.fill()
                if run.tasks:
                    run.collect(poll_seconds)
                else:
                    time.sleep(poll_seconds if (status.waiting or run.unstored) else 0)
                run.retry_unstored()
                run.recheck_waiting(recheck_seconds)
                if not (run.queue or run.tasks or status.waiting):
                    run.give_up_unstored()
                progress = executor.progress()
                status.running_steps = sum(steps for job_id, steps in progress.items() if job_id in status.running)
                if on_update:
                    on_update(status)
        except BaseException:
            run.interrupted()
            raise
    executor.shutdown()
    return status
