"""Sweeps: expand a grid into run configurations, plan what is missing, run it resumably.

Job identity is the hash of the full run configuration (:func:`config_key`), so a sweep
run again finds its finished jobs and runs only what is missing, failed or was
interrupted. The coordinating process is the only writer of the database, and it commits
each job the moment its outcome arrives.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

from sqlalchemy import select

from taskexp.agents.config import PPOHyperparameters, RunConfig
from taskexp.jobs.executor import Executor
from taskexp.storage import Database, Job
from taskexp.storage.provenance import config_key


def expand_grid(env: str, method: str, stds: Iterable[float], nsrs: Iterable[float | None],
                seeds: Iterable[int], steps: int, power: float | None = 0.0,
                hyperparameters: PPOHyperparameters | None = None, **run_options) -> list[RunConfig]:
    """One :class:`RunConfig` per (std, nsr, seed), in that nesting order (stable keys)."""
    nsr_values = [None] if method == "ppo" else list(nsrs)
    configs = [RunConfig(env, method, float(std), None if nsr is None else float(nsr), power, int(seed), steps,
                         hyperparameters=hyperparameters, **run_options)
               for std, nsr, seed in itertools.product(stds, nsr_values, seeds)]
    unique = {config_key(c.to_config()): c for c in configs}
    return list(unique.values())


@dataclass
class Plan:
    """What a sweep still has to do."""

    total: int
    done: int
    todo: list[tuple[int, dict]] = field(default_factory=list)  # (job id, config)


def plan_sweep(db: Database, configs: list[dict], record: bool = True) -> Plan:
    """Match job configurations (``RunConfig.to_config()`` dicts) against stored jobs.

    Finished jobs are skipped; an unfinished job of the same key (pending, failed, or
    running from an interrupted sweep) is reused; otherwise a pending job is recorded
    (unless ``record`` is false, as for ``--dry-run``).
    """
    keyed = [(config_key(config), config) for config in configs]
    kinds = {config["kind"] for config in configs}
    with db.session() as session:
        jobs = list(session.scalars(select(Job).where(Job.kind.in_(kinds)).order_by(Job.id)))
    done = {job.key for job in jobs if job.status == "done"}
    unfinished = {job.key: job.id for job in jobs if job.status != "done"}
    plan = Plan(total=len(keyed), done=sum(key in done for key, _ in keyed))
    for key, config in keyed:
        if key in done:
            continue
        job_id = unfinished.get(key)
        if job_id is None and record:
            job_id = db.add_job(config, seed=config.get("seed"))
        plan.todo.append((job_id if job_id is not None else -1, config))
    return plan


@dataclass
class SweepStatus:
    """Live counters of a running sweep (what the progress display shows)."""

    total: int
    done: int
    failed: int = 0
    running: set[int] = field(default_factory=set)
    finished_steps: int = 0  # environment steps of jobs finished in this session
    running_steps: int = 0  # environment steps reported so far by running jobs
    started: float = field(default_factory=time.perf_counter)

    @property
    def steps(self) -> int:
        return self.finished_steps + self.running_steps

    @property
    def steps_per_second(self) -> float:
        return self.steps / max(time.perf_counter() - self.started, 1e-9)


def run_sweep(db: Database, plan: Plan, executor: Executor,
              on_update: Callable[[SweepStatus], None] | None = None, poll_seconds: float = 0.5) -> SweepStatus:
    """Run the planned jobs on ``executor``; commit each outcome as it arrives.

    On Ctrl-C (KeyboardInterrupt) the workers are stopped, the interrupted jobs are put back
    to ``pending`` and the exception propagates: every finished job is already committed.
    """
    status = SweepStatus(total=plan.total, done=plan.done)
    queue = list(plan.todo)
    step_target = {job_id: config.get("steps", 0) for job_id, config in queue}
    try:
        while queue or status.running:
            while queue and len(status.running) < executor.capacity:
                job_id, config = queue.pop(0)
                db.mark_running(job_id)
                status.running.add(job_id)
                executor.submit([(job_id, config)])
            for outcome in executor.wait(poll_seconds):
                status.running.discard(outcome.job_id)
                if outcome.error is None:
                    db.finish_job(outcome.job_id, outcome.rows)
                    status.done += 1
                    status.finished_steps += step_target[outcome.job_id]
                else:
                    db.fail_job(outcome.job_id, outcome.error)
                    status.failed += 1
            status.running_steps = sum(steps for job_id, steps in executor.progress().items() if job_id in status.running)
            if on_update:
                on_update(status)
    except BaseException:
        executor.shutdown(kill=True)
        for job_id in status.running:
            db.requeue_job(job_id, "interrupted")
        raise
    executor.shutdown()
    return status
