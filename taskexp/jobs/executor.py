"""Executors: where jobs run. A small interface that local processes and Dask both serve.

An executor takes *tasks* — lists of one or more ``(job_id, config)`` members — and hands
back one :class:`JobOutcome` per job as tasks finish. Workers run :func:`run_task`; they
never touch the database: they return result rows and report progress (environment steps
per job) to the coordinating process.
"""

from __future__ import annotations

import multiprocessing
import queue as queue_module
import traceback
from abc import ABC, abstractmethod
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import partial
from typing import Callable, Iterator

ResultRows = list[tuple[str, dict]]
Member = tuple[int, dict]  # (job id, job configuration)
ReportFn = Callable[[int, int], None]  # report(job id, environment steps done)


@dataclass
class JobOutcome:
    """A finished job: its result rows, or the error that ended it."""

    job_id: int
    rows: ResultRows | None = None
    error: str | None = None


def run_job(config: dict, progress: Callable[[int], None] | None = None) -> ResultRows:
    """Run one job configuration in this process, dispatching on ``config["kind"]``.

    ``train`` runs :func:`taskexp.agents.train.train`; ``call`` runs the function named by
    ``config["target"]`` (``"module:function"``, called as ``function(config, progress)``),
    which lets other job kinds (and the tests) use the same executors.
    """
    if config["kind"] == "train":
        from taskexp.agents.config import RunConfig
        from taskexp.agents.train import train

        return train(RunConfig.from_config(config), progress)
    if config["kind"] == "call":
        import importlib

        module, _, function = config["target"].partition(":")
        return getattr(importlib.import_module(module), function)(config, progress)
    raise ValueError(f"unknown job kind {config['kind']!r}")


def run_task(members: list[Member], report: ReportFn | None = None) -> list[JobOutcome]:
    """Run one task in this process: its jobs one after another, one outcome per job.

    A job that raises is a failed outcome, not a crash; the other members still run.

    :param members: ``(job_id, config)`` pairs; a single job is a task of one.
    :param report: called as ``report(job_id, steps)`` with each job's progress.
    """
    outcomes = []
    for job_id, config in members:
        progress = None if report is None else partial(report, job_id)
        try:
            outcomes.append(JobOutcome(job_id, rows=run_job(config, progress)))
        except Exception as exc:  # a failing job is an outcome, not a crash
            outcomes.append(JobOutcome(job_id, error=_describe(exc)))
    return outcomes


class Executor(ABC):
    """Runs tasks; at most :attr:`capacity` tasks at once are worth submitting."""

    capacity: int = 1

    @abstractmethod
    def submit(self, members: list[Member]) -> None:
        """Start a task of one or more ``(job_id, config)`` members."""

    @abstractmethod
    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        """Outcomes (one per job) of tasks that finished within ``timeout`` seconds (possibly none)."""

    def progress(self) -> dict[int, int]:
        """Latest environment-step count reported by each running job."""
        return {}

    def shutdown(self, kill: bool = False) -> None:
        """Release workers; ``kill`` terminates running jobs."""


class InlineExecutor(Executor):
    """Runs each job synchronously in the calling process (tests, debugging, ``--workers 0``)."""

    def __init__(self):
        self._done: list[JobOutcome] = []
        self._steps: dict[int, int] = {}

    def submit(self, members: list[Member]) -> None:
        self._done += run_task(members, self._steps.__setitem__)

    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        done, self._done = self._done, []
        yield from done

    def progress(self) -> dict[int, int]:
        return dict(self._steps)


_progress_queue = None


def _init_worker(progress_queue) -> None:
    global _progress_queue
    import torch

    torch.set_num_threads(1)  # two workers, one core each
    _progress_queue = progress_queue


def _report_to_queue(job_id: int, steps: int) -> None:
    if _progress_queue is not None:
        _progress_queue.put((job_id, steps))


def _worker_run(members: list[Member]) -> list[JobOutcome]:
    return run_task(members, _report_to_queue)


def _describe(exc: BaseException) -> str:
    last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" (at {last[0].filename}:{last[0].lineno})" if last else ""
    return f"{type(exc).__name__}: {exc}{where}"


class ProcessPoolJobExecutor(Executor):
    """Runs jobs on ``workers`` processes (spawned, one torch thread each).

    Each worker is its own single-process pool, so a worker that dies (killed, out of
    memory) fails only the job it was running; that worker is replaced for the next job.
    """

    def __init__(self, workers: int = 2):
        self.capacity = workers
        self._context = multiprocessing.get_context("spawn")
        self._queue = self._context.Queue()
        self._pools = [self._new_pool() for _ in range(workers)]
        self._futures: dict[Future, tuple[list[int], int]] = {}  # future -> (job ids, pool slot)
        self._steps: dict[int, int] = {}

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(1, mp_context=self._context, initializer=_init_worker, initargs=(self._queue,))

    def submit(self, members: list[Member]) -> None:
        busy = {slot for _, slot in self._futures.values()}
        slot = next(i for i in range(self.capacity) if i not in busy)
        try:
            future = self._pools[slot].submit(_worker_run, members)
        except BrokenProcessPool:
            self._pools[slot] = self._new_pool()
            future = self._pools[slot].submit(_worker_run, members)
        self._futures[future] = ([job_id for job_id, _ in members], slot)

    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        if not self._futures:
            return
        done, _ = wait(list(self._futures), timeout=timeout, return_when=FIRST_COMPLETED)
        for future in done:
            job_ids, slot = self._futures.pop(future)
            for job_id in job_ids:
                self._steps.pop(job_id, None)
            try:
                yield from future.result()
            except BrokenProcessPool:
                self._pools[slot].shutdown(wait=False)
                self._pools[slot] = self._new_pool()
                died = "worker process died while running this job"
                yield from (JobOutcome(job_id, error=died) for job_id in job_ids)
            except Exception as exc:
                yield from (JobOutcome(job_id, error=_describe(exc)) for job_id in job_ids)

    def progress(self) -> dict[int, int]:
        running = {job_id for job_ids, _ in self._futures.values() for job_id in job_ids}
        while True:
            try:
                job_id, steps = self._queue.get_nowait()
            except (queue_module.Empty, OSError, EOFError):
                break
            if job_id in running:
                self._steps[job_id] = steps
        return dict(self._steps)

    def shutdown(self, kill: bool = False) -> None:
        for pool in self._pools:
            if kill:
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
            pool.shutdown(wait=not kill, cancel_futures=True)
        self._futures.clear()
