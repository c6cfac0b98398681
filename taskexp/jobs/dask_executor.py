"""A Dask executor: sweep tasks on a ``distributed`` cluster (one scheduler, workers on any machines).

The coordinating process submits each task (one or more ``(job_id, config)`` members) to the
scheduler and stays the only writer of the results database: a worker needs only the
installed package; it runs :func:`taskexp.jobs.executor.run_task` and returns the result rows.

Progress travels as Dask *worker events*: ``Worker.log_event`` puts ``[sweep, job_id, steps]``
on the worker's batched stream to the scheduler (fire and forget, no round trip), and the
scheduler forwards it to the subscribed clients. All sweeps share one topic, whose log the
scheduler caps (``distributed.admin.low-level-log-length``, 1,000 events), so a long-lived scheduler's
memory stays bounded; each executor keeps the events of its own ``sweep`` id.

Failures:

* **A worker dies mid-task** (killed, out of memory, machine lost): the scheduler runs the
  task again on another worker, up to its ``distributed.scheduler.allowed-failures`` (Dask's
  default: 3). Beyond that the future ends in ``KilledWorker`` and its jobs are *failed*
  outcomes, which the next sweep retries. A future delivers its result once, so a job is
  stored once.
* **The scheduler is lost**: the client cancels every future. :meth:`DaskJobExecutor.wait`
  first yields every outcome that had arrived (the sweep commits each as it is yielded),
  then raises :class:`SchedulerLost`; the sweep puts the jobs still running back to pending.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import CancelledError
from contextlib import ExitStack, contextmanager, suppress
from typing import Any

from taskexp.errors import TaskexpError
from taskexp.jobs.executor import Executor, JobOutcome, Member, _describe, run_task
from taskexp.storage.provenance import git_commit, package_versions

CAPACITY_REFRESH_S = 2.0  # how often the number of worker threads is asked of the scheduler
PROGRESS_TOPIC = "taskexp-progress"


class SchedulerLost(TaskexpError):
    """The Dask scheduler went away while jobs were running."""


def dask_task(members: list[Member], sweep: str, expected: dict[str, str | None],
              tensorboard: str | None = None) -> list[JobOutcome]:
    """Worker side of a task: one torch thread, progress as worker events on :data:`PROGRESS_TOPIC`.

    :param members: ``(job_id, config)`` pairs, run by :func:`run_task`.
    :param sweep: the submitting executor's id, sent with every progress event.
    :param expected: the coordinator's :func:`provenance`; a worker that differs fails the jobs
        instead of running them (the coordinator stamps its own versions on every stored result).
    :param tensorboard: directory of the TensorBoard event logs, on the worker's machine.
    """
    from distributed import get_worker

    worker = get_worker()
    mismatch = provenance_mismatch(expected)
    if mismatch:
        return [JobOutcome(job_id, error=f"Dask worker {worker.address} {mismatch}") for job_id, _ in members]
    _one_torch_thread()

    def report(job_id: int, steps: int) -> None:
        worker.log_event(PROGRESS_TOPIC, [sweep, job_id, int(steps)])

    return run_task(members, report, tensorboard)


def provenance() -> dict[str, str | None]:
    """What a stored result depends on: package versions and the taskexp git commit (``None`` if unknown)."""
    return {**package_versions(), "git commit": git_commit()}


def provenance_mismatch(expected: dict[str, str | None]) -> str | None:
    """How this process differs from ``expected`` (names known on both sides), or ``None``."""
    here = provenance()
    differ = [f"{name} {here[name]} (coordinator: {value})" for name, value in expected.items()
              if value is not None and here.get(name) is not None and here[name] != value]
    if not differ:
        return None
    return f"runs {', '.join(differ)}: install the coordinator's taskexp and packages on every worker"


def _one_torch_thread() -> None:
    """``torch.set_num_threads(1)``; a worker that has not imported torch yet gets ``OMP_NUM_THREADS=1``,
    which torch reads when it is imported (a job that needs no torch does not pay for importing it)."""
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    else:
        os.environ["OMP_NUM_THREADS"] = "1"


@contextmanager
def _quiet_dask_logs() -> Iterator[None]:
    """Raise Dask's own stream handlers to CRITICAL (it logs a lost scheduler as tracebacks)."""
    handlers = [h for h in logging.getLogger("distributed").handlers if isinstance(h, logging.StreamHandler)]
    levels = [handler.level for handler in handlers]
    for handler in handlers:
        handler.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for handler, level in zip(handlers, levels, strict=True):
            handler.setLevel(level)


class DaskJobExecutor(Executor):
    """Runs tasks on a Dask cluster: an existing scheduler, or a ``LocalCluster`` of its own.

    :param scheduler: address of a running scheduler (``tcp://host:8786``); ``None`` starts a
        ``LocalCluster`` of ``workers`` single-threaded worker processes on this machine.
    :param workers: worker processes of the local cluster (ignored with ``scheduler``).
    :param connect_timeout: seconds to reach ``scheduler`` before giving up.
    :param allowed_failures: worker deaths a task survives (local cluster only; a remote
        scheduler uses its own ``distributed.scheduler.allowed-failures``); ``None``: Dask's default.

    :attr:`capacity` is the number of worker threads the scheduler knows (at least 1),
    refreshed as workers come and go, so a sweep keeps every worker busy and no more.
    """

    def __init__(self, scheduler: str | None = None, workers: int = 2, connect_timeout: float = 10.0,
                 allowed_failures: int | None = None, tensorboard: str | None = None):
        import dask
        from distributed import Client, LocalCluster

        self._cluster: Any = None  # a LocalCluster of our own, if any
        self._futures: dict[Any, list[int]] = {}  # distributed.Future -> job ids of its task
        self._steps: dict[int, int] = {}
        self._finished = threading.Event()
        self._sweep = uuid.uuid4().hex
        self._closed = False
        self._capacity_checked = 0.0
        self._provenance = provenance()
        self.tensorboard = tensorboard  # where the workers write TensorBoard event logs (their file systems)
        # Dask logs a lost connection as tracebacks; the sweep reports it as one line instead.
        self._quiet = ExitStack()
        self._quiet.enter_context(_quiet_dask_logs())
        if scheduler is None:
            settings = {} if allowed_failures is None else {"distributed.scheduler.allowed-failures": allowed_failures}
            try:
                with dask.config.set(settings):
                    self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                 dashboard_address=":0", silence_logs=logging.CRITICAL)
                self._client = Client(self._cluster, set_as_default=False)
            except BaseException:
                self.shutdown(kill=True)
                raise
        else:
            try:
                self._client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
            except Exception as exc:  # refused, unknown host, timeout
                self._quiet.close()
                reason = " ".join(str(exc).split()) or type(exc).__name__
                raise TaskexpError(f"cannot reach the Dask scheduler at {scheduler} within {connect_timeout:g} s: "
                                   f"{reason}") from None
        scheduler_rpc = self._client.scheduler
        if scheduler_rpc is None or not scheduler_rpc.address:
            raise TaskexpError("the Dask client is connected to no scheduler")
        self.address: str = scheduler_rpc.address
        self._client.subscribe_topic(PROGRESS_TOPIC, self._on_progress)
        self._refresh_capacity(force=True)

    # --- coordinator side -----------------------------------------------------------

    def submit(self, members: list[Member]) -> None:
        job_ids = [job_id for job_id, _ in members]
        if self._client.status in ("closing", "closed"):
            raise self._lost()
        future = self._client.submit(dask_task, members, self._sweep, self._provenance, self.tensorboard,
                                     key=f"taskexp-job-{job_ids[0]}-{uuid.uuid4().hex}", pure=False)
        self._futures[future] = job_ids
        future.add_done_callback(lambda _: self._finished.set())

    def wait(self, timeout: float) -> Iterator[JobOutcome]:
        self._refresh_capacity()
        if not self._futures:
            return
        if not any(future.done() for future in self._futures):
            self._finished.wait(timeout)
        self._finished.clear()
        lost = self._client.status not in ("running", "connecting")
        for future in [future for future in self._futures if future.done()]:
            job_ids = self._futures.pop(future)
            for job_id in job_ids:
                self._steps.pop(job_id, None)
            outcomes = self._outcomes(future, job_ids)
            if outcomes is None:
                lost = True
            else:
                yield from outcomes
        if lost:
            raise self._lost()

    def progress(self) -> dict[int, int]:
        running = {job_id for job_ids in self._futures.values() for job_id in job_ids}
        return {job_id: steps for job_id, steps in list(self._steps.items()) if job_id in running}

    def shutdown(self, kill: bool = False) -> None:
        """Close the client (and the local cluster, whose worker processes end with it).

        With ``kill`` the local cluster's workers stop at once. On a remote cluster ``kill`` cancels
        this sweep's tasks: a worker that is inside a job finishes it and drops the result (Dask
        does not interrupt a running function).
        """
        if self._closed:
            return
        self._closed = True
        futures, self._futures = list(self._futures), {}
        client = getattr(self, "_client", None)  # none if starting the local cluster failed
        if client is not None:
            with suppress(Exception):
                if futures and client.status == "running":
                    client.cancel(futures, force=kill)
            with suppress(Exception):
                client.close(timeout=5)
        if self._cluster is not None:
            with suppress(Exception):
                if kill:
                    self._cluster.sync(self._stop_local_workers)
                self._cluster.close(timeout=10)
        self._quiet.close()

    # --- helpers --------------------------------------------------------------------

    def _lost(self) -> SchedulerLost:
        return SchedulerLost(f"lost the Dask scheduler at {self.address}; finished jobs are stored, "
                             "run the sweep again to resume the rest")

    def _on_progress(self, event: tuple) -> None:
        """Scheduler-forwarded worker event ``(timestamp, [sweep, job_id, steps])`` (client event loop thread)."""
        sweep, job_id, steps = event[1]
        if sweep == self._sweep:
            self._steps[job_id] = steps

    def _outcomes(self, future, job_ids: list[int]) -> list[JobOutcome] | None:
        """The outcomes of a finished future; ``None`` if it was cancelled (the scheduler was lost)."""
        from distributed import KilledWorker

        try:
            return future.result()
        except CancelledError:
            return None
        except KilledWorker as exc:
            error = (f"Dask worker died while running this job, on {exc.allowed_failures + 1} workers "
                     f"(last {exc.last_worker.address}); the next sweep retries it")
        except Exception as exc:  # e.g. a scheduler or worker that cannot load taskexp
            error = " ".join(_describe(exc).split())
        return [JobOutcome(job_id, error=error) for job_id in job_ids]

    async def _stop_local_workers(self) -> None:
        """Stop the local cluster's worker processes now (Dask's own close gives running tasks 4 s)."""
        import asyncio

        await asyncio.gather(*(worker.close(timeout=0.5) for worker in self._cluster.workers.values()))

    def _refresh_capacity(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._capacity_checked < CAPACITY_REFRESH_S:
            return
        self._capacity_checked = now
        if self._client.status != "running":
            return
        with suppress(Exception):
            self.capacity = max(1, sum(self._client.nthreads().values()))
