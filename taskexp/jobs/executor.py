"""Executors: where jobs run. A small interface that local processes and a distributed engine serve.

An executor takes *tasks* — lists of one or more ``(job_id, config)`` members — and hands
back one :class:`JobOutcome` per job as tasks finish. Workers run :func:`run_task`; they
never touch the database: they return result rows and report progress (environment steps
per job) to the coordinating process.

Worker processes of :class:`ProcessPoolJobExecutor` watch their parent: when the
coordinating process dies (``kill -9``, a crash) they exit within about
:data:`WATCHDOG_SECONDS` instead of computing a result nobody will store.
"""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import partial

from taskexp.errors import TaskexpError
from taskexp.trainers import ResultRows

Member = tuple[int, dict]  # (job id, job configuration)
ReportFn = Callable[[int, int], None]  # report(job id, environment steps done)
WATCHDOG_SECONDS = 0.5


@dataclass
class JobOutcome:
    """A finished job: its result rows, or the error that ended it."""

    job_id: int
    rows: ResultRows | None = None
    error: str | None = None


def run_job(config: dict, progress: Callable[[int], None] | None = None,
            tensorboard: str | None = None) -> ResultRows:
    """Run one job configuration in this process, dispatching on ``config["kind"]``.

    ``train`` runs the configuration's trainer (:mod:`taskexp.trainers.registry`), whose rows carry the final
    policy's bytes (the coordinating process stores or drops them: ``--no-save-policy`` is its choice, not part
    of the configuration) and end with a ``provenance`` row, this machine's
    (:func:`~taskexp.storage.provenance.machine_provenance`, folded into the job's ``versions`` by
    :meth:`Database.finish_job`); ``tensorboard`` (a directory, like ``--no-save-policy`` no part of the
    configuration) makes the trainer write the run's TensorBoard event log there; ``call`` runs the function named by
    ``config["target"]`` (``"module:function"``, called as ``function(config, progress)``),
    which lets other job kinds (and the tests) use the same executors.
    """
    if config["kind"] == "train":
        [rows] = _train([config], progress, tensorboard)
        return [*rows, machine_row()]
    if config["kind"] == "call":
        return _function(config["target"])(config, progress)
    raise TaskexpError(f"unknown job kind {config['kind']!r}")


def _function(target: str) -> Callable:
    import importlib

    module, _, function = target.partition(":")
    return getattr(importlib.import_module(module), function)


def machine_row() -> tuple[str, dict]:
    """The ``provenance`` row of a training job run in this process (after training: the torch threads it used)."""
    from taskexp.storage.provenance import PROVENANCE, machine_provenance

    return PROVENANCE, machine_provenance()


def _train(configs: list[dict], progress: Callable[[int], None] | None, tensorboard: str | None) -> list[ResultRows]:
    """Train stored ``train`` configurations as one task on their trainer
    (:func:`~taskexp.trainers.registry.task_trainer`), saving the final policies; the trainer is loaded before
    the configurations are rebuilt (a missing one fails first)."""
    from taskexp.agents.config import RunConfig
    from taskexp.trainers.registry import task_trainer

    trainer = task_trainer(configs)
    trainer.load()
    return trainer.run([RunConfig.from_config(config) for config in configs], progress, save_policy=True,
                       tensorboard=tensorboard)


def run_group(configs: list[dict], progress: Callable[[int], None] | None = None,
              tensorboard: str | None = None) -> list[ResultRows]:
    """Run several jobs as one task (e.g. lock-step training); one list of rows per configuration.

    ``train`` jobs go to their trainer's :meth:`~taskexp.trainers.registry.Trainer.run` (the batched trainer:
    ``taskexp.trainers.batched.train_group(configs, progress)``); ``call`` jobs to the function named by their
    common ``config["group_target"]``, called the same way.
    """
    kinds = {config["kind"] for config in configs}
    if kinds == {"train"}:
        return [[*rows, machine_row()] for rows in _train(configs, progress, tensorboard)]
    if kinds == {"call"} and len({config.get("group_target") for config in configs}) == 1 and configs[0].get(
            "group_target"):
        return _function(configs[0]["group_target"])(configs, progress)
    raise TaskexpError(f"jobs of kind {', '.join(sorted(kinds))} cannot run as one task of {len(configs)}")


def run_task(members: list[Member], report: ReportFn | None = None,
             tensorboard: str | None = None) -> list[JobOutcome]:
    """Run one task in this process; one outcome per member.

    A task of one runs :func:`run_job`; a task of several runs :func:`run_group` (its members
    share one progress count). An error is a failed outcome of every member, not a crash.

    :param members: ``(job_id, config)`` pairs; a single job is a task of one.
    :param report: called as ``report(job_id, steps)`` with each job's progress.
    :param tensorboard: directory of the training jobs' TensorBoard event logs (:func:`run_job`), or ``None``.
    """
    ids = [job_id for job_id, _ in members]
    try:
        if len(members) == 1:
            progress = None if report is None else partial(report, ids[0])
            return [JobOutcome(ids[0], rows=run_job(members[0][1], progress, tensorboard))]

        def progress_all(steps: int) -> None:
            for job_id in ids:
                report(job_id, steps)  # type: ignore[misc]  # only passed on when report is given

        rows = run_group([config for _, config in members], None if report is None else progress_all, tensorboard)
        if len(rows) != len(members):
            raise TaskexpError(f"a task of {len(members)} jobs returned {len(rows)} results")
        return [JobOutcome(job_id, rows=job_rows) for job_id, job_rows in zip(ids, rows, strict=True)]
    except Exception as exc:  # a failing job is an outcome, not a crash
        return [JobOutcome(job_id, error=_describe(exc)) for job_id in ids]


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
        """Release workers; ``kill`` terminates running tasks."""
        return None


class InlineExecutor(Executor):
    """Runs each task synchronously in the calling process (tests, debugging, ``--workers 0``)."""

    def __init__(self, tensorboard: str | None = None):
        self._done: list[JobOutcome] = []
        self._steps: dict[int, int] = {}
        self.tensorboard = tensorboard  # directory of the TensorBoard event logs (run_job), or None

    def submit(self, members: list[Member]) -> None:
        self._done += run_task(members, self._steps.__setitem__, self.tensorboard)

    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        done, self._done = self._done, []
        yield from done

    def progress(self) -> dict[int, int]:
        return dict(self._steps)


_progress_queue = None


def _watch_parent(parent: int, interval: float = WATCHDOG_SECONDS) -> None:
    """Exit this worker as soon as its parent (the coordinating process) is gone."""
    while True:
        time.sleep(interval)
        if os.getppid() != parent:
            os._exit(70)


def _init_worker(progress_queue, parent: int) -> None:
    global _progress_queue
    # One torch thread per worker: set before anything imports torch (the trainers also call
    # torch.set_num_threads(1)); not importing torch here keeps non-training workers light.
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    threading.Thread(target=_watch_parent, args=(parent,), name="taskexp-watchdog", daemon=True).start()
    if os.getppid() != parent:
        os._exit(70)
    _progress_queue = progress_queue


def _report_to_queue(job_id: int, steps: int) -> None:
    if _progress_queue is not None:
        _progress_queue.put((job_id, steps))


def _worker_run(members: list[Member], tensorboard: str | None = None) -> list[JobOutcome]:
    return run_task(members, _report_to_queue, tensorboard)


def _describe(exc: BaseException) -> str:
    last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" (at {last[0].filename}:{last[0].lineno})" if last else ""
    return f"{type(exc).__name__}: {exc}{where}"


class ProcessPoolJobExecutor(Executor):
    """Runs tasks on ``workers`` processes (spawned, one torch thread each).

    Each worker is its own single-process pool, so a worker that dies (killed, out of
    memory) fails only the task it was running; that worker is replaced for the next task.
    """

    def __init__(self, workers: int = 2, tensorboard: str | None = None):
        self.capacity = workers
        self.tensorboard = tensorboard  # directory of the TensorBoard event logs (run_job), or None
        self._context = multiprocessing.get_context("spawn")
        self._queue = self._context.Queue()
        self._pools = [self._new_pool() for _ in range(workers)]
        self._futures: dict[Future, tuple[list[int], int]] = {}  # future -> (job ids, pool slot)
        self._steps: dict[int, int] = {}

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(1, mp_context=self._context, initializer=_init_worker,
                                   initargs=(self._queue, os.getpid()))

    def submit(self, members: list[Member]) -> None:
        busy = {slot for _, slot in self._futures.values()}
        slot = next(i for i in range(self.capacity) if i not in busy)
        try:
            future = self._pools[slot].submit(_worker_run, members, self.tensorboard)
        except BrokenProcessPool:
            self._pools[slot] = self._new_pool()
            future = self._pools[slot].submit(_worker_run, members, self.tensorboard)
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
                outcomes = future.result()
            except BrokenProcessPool:
                self._pools[slot].shutdown(wait=False)
                self._pools[slot] = self._new_pool()
                outcomes = [JobOutcome(job_id, error="worker process died while running this job")
                            for job_id in job_ids]
            except Exception as exc:
                outcomes = [JobOutcome(job_id, error=_describe(exc)) for job_id in job_ids]
            yield from outcomes

    def progress(self) -> dict[int, int]:
        running = {job_id for job_ids, _ in self._futures.values() for job_id in job_ids}
        while True:
            try:
                job_id, steps = self._queue.get_nowait()
            except (queue_module.Empty, OSError, EOFError, ValueError):
                break
            if job_id in running:
                self._steps[job_id] = steps
        return dict(self._steps)

    def shutdown(self, kill: bool = False) -> None:
        """Release the workers; ``kill`` terminates them (and waits up to 2 s each before SIGKILL)."""
        processes = [process for pool in self._pools for process in list(getattr(pool, "_processes", {}).values())]
        if kill:
            for process in processes:
                process.terminate()
        for pool in self._pools:
            pool.shutdown(wait=not kill, cancel_futures=True)
        if kill:
            deadline = time.monotonic() + 2.0
            for process in processes:
                process.join(max(0.0, deadline - time.monotonic()))
                if process.is_alive():
                    process.kill()
        self._futures.clear()
