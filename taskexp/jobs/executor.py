"""Executors: where jobs run. A small interface so a distributed engine can serve it later.

An executor takes ``(job_id, config)`` pairs and hands back :class:`JobOutcome` objects as
jobs finish. Workers never touch the database; they return result rows and report
progress (environment steps) through a queue.
"""

from __future__ import annotations

import multiprocessing
import queue as queue_module
import traceback
from abc import ABC, abstractmethod
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Callable, Iterator

ResultRows = list[tuple[str, dict]]


@dataclass
class JobOutcome:
    """A finished job: its result rows, or the error that ended it."""

    job_id: int
    rows: ResultRows | None = None
    error: str | None = None


def run_job(config: dict, progress: Callable[[int], None] | None = None) -> ResultRows:
    """Run one job configuration in this process, dispatching on ``config["kind"]``.

    ``train`` runs the configuration's trainer (:func:`taskexp.trainers.train`); ``call`` runs the function named by
    ``config["target"]`` (``"module:function"``, called as ``function(config, progress)``),
    which lets other job kinds (and the tests) use the same executors.
    """
    if config["kind"] == "train":
        from taskexp.agents.config import RunConfig
        from taskexp.trainers import train

        return train(RunConfig.from_config(config), progress)
    if config["kind"] == "call":
        import importlib

        module, _, function = config["target"].partition(":")
        return getattr(importlib.import_module(module), function)(config, progress)
    raise ValueError(f"unknown job kind {config['kind']!r}")


class Executor(ABC):
    """Runs jobs; at most :attr:`capacity` at once are worth submitting."""

    capacity: int = 1

    @abstractmethod
    def submit(self, job_id: int, config: dict) -> None:
        """Start a job."""

    @abstractmethod
    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        """Outcomes of jobs that finished within ``timeout`` seconds (possibly none)."""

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

    def submit(self, job_id: int, config: dict) -> None:
        try:
            rows = run_job(config, lambda steps: self._steps.__setitem__(job_id, steps))
            self._done.append(JobOutcome(job_id, rows=rows))
        except Exception as exc:  # a failing job is an outcome, not a crash
            self._done.append(JobOutcome(job_id, error=_describe(exc)))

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


def _worker_run(job_id: int, config: dict) -> ResultRows:
    def report(steps: int) -> None:
        if _progress_queue is not None:
            _progress_queue.put((job_id, steps))

    return run_job(config, report)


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
        self._futures: dict[Future, tuple[int, int]] = {}  # future -> (job id, pool slot)
        self._steps: dict[int, int] = {}

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(1, mp_context=self._context, initializer=_init_worker, initargs=(self._queue,))

    def submit(self, job_id: int, config: dict) -> None:
        busy = {slot for _, slot in self._futures.values()}
        slot = next(i for i in range(self.capacity) if i not in busy)
        try:
            future = self._pools[slot].submit(_worker_run, job_id, config)
        except BrokenProcessPool:
            self._pools[slot] = self._new_pool()
            future = self._pools[slot].submit(_worker_run, job_id, config)
        self._futures[future] = (job_id, slot)

    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        if not self._futures:
            return
        done, _ = wait(list(self._futures), timeout=timeout, return_when=FIRST_COMPLETED)
        for future in done:
            job_id, slot = self._futures.pop(future)
            self._steps.pop(job_id, None)
            try:
                yield JobOutcome(job_id, rows=future.result())
            except BrokenProcessPool:
                self._pools[slot].shutdown(wait=False)
                self._pools[slot] = self._new_pool()
                yield JobOutcome(job_id, error="worker process died while running this job")
            except Exception as exc:
                yield JobOutcome(job_id, error=_describe(exc))

    def progress(self) -> dict[int, int]:
        running = {job_id for job_id, _ in self._futures.values()}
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
