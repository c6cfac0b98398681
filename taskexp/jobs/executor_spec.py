"""Which executor runs a sweep: local worker processes (the default) or a Dask cluster."""

from __future__ import annotations

import math
from dataclasses import dataclass

from taskexp.errors import ConfigError
from taskexp.jobs.executor import Executor

EXECUTORS = ("processes", "dask")
DEFAULT_WORKERS = 2
MAX_LOCAL_WORKERS = 256


@dataclass(frozen=True)
class ExecutorSpec:
    """An executor choice, validated once here (errors name the fields; the CLI shows them as flags).

    :param kind: ``processes`` (:class:`~taskexp.jobs.executor.ProcessPoolJobExecutor`) or ``dask``
        (:class:`~taskexp.jobs.dask_executor.DaskJobExecutor`).
    :param workers: local worker processes (``None``: :data:`DEFAULT_WORKERS`); 0 runs the jobs in
        this process (``processes`` only). Not allowed with ``scheduler``: the cluster's workers run the jobs.
    :param scheduler: address of a running Dask scheduler (``dask`` only); ``None`` starts a local cluster.
    :param connect_timeout: seconds to reach ``scheduler``.
    """

    kind: str = "processes"
    workers: int | None = None
    scheduler: str | None = None
    connect_timeout: float = 10.0

    def __post_init__(self):
        if self.kind not in EXECUTORS:
            raise ConfigError("executor", f"must be {' or '.join(EXECUTORS)}, got {self.kind!r}")
        if self.scheduler is not None:
            if self.kind != "dask":
                raise ConfigError("scheduler", "is only used by the dask executor")
            _check_address(self.scheduler)
            if self.workers is not None:
                raise ConfigError("workers", "does not apply with a scheduler address: the cluster runs the jobs")
        least = 1 if self.kind == "dask" else 0
        if self.workers is not None and not least <= self.workers <= MAX_LOCAL_WORKERS:
            raise ConfigError("workers", f"must lie in [{least}, {MAX_LOCAL_WORKERS}] for the {self.kind} executor, "
                                         f"got {self.workers}")
        if not (math.isfinite(self.connect_timeout) and self.connect_timeout > 0):
            raise ConfigError("connect_timeout", f"must be a positive number of seconds, got {self.connect_timeout:g}")

    def build(self, tensorboard: str | None = None) -> Executor:
        """Start the executor (for Dask: connect to the scheduler, or start the local cluster); ``tensorboard``:
        the directory where its workers write the TensorBoard event logs of training jobs."""
        workers = DEFAULT_WORKERS if self.workers is None else self.workers
        if self.kind == "dask":
            from taskexp.jobs.dask_executor import DaskJobExecutor

            return DaskJobExecutor(self.scheduler, workers, self.connect_timeout, tensorboard=tensorboard)
        from taskexp.jobs.executor import InlineExecutor, ProcessPoolJobExecutor

        return ProcessPoolJobExecutor(workers, tensorboard) if workers > 0 else InlineExecutor(tensorboard)


def _check_address(address: str) -> None:
    """A scheduler address must name a host and a port (``tcp://HOST:PORT``, ``tls://...``, or ``HOST:PORT``)."""
    from distributed.comm import get_address_host_port

    try:
        host, _ = get_address_host_port(address)
    except ValueError as exc:
        raise ConfigError("scheduler", f"{address!r} is not an address such as tcp://HOST:8786 ({exc})") from None
    if not host:
        raise ConfigError("scheduler", f"{address!r} names no host; use an address such as tcp://HOST:8786")
