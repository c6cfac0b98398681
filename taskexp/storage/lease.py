"""Who runs a job: the owner of a ``running`` row, its liveness and its lease.

A process that claims a job writes itself into the row (host name, pid and the process'
start time, which tells a reused pid from the original process) and refreshes
``heartbeat_at`` every :data:`HEARTBEAT_SECONDS` while the job runs. Another process may
take the job over (reclaim it) when

* the owner ran on this host and is gone (no such pid, a zombie, or a different process
  under the same pid), which is noticed at once, or
* the heartbeat is older than :data:`LEASE_SECONDS` (an owner on another host, or one that
  hangs), or the row has no owner at all (a ``running`` row written by schema-1 code).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import datetime, timedelta
from functools import lru_cache
from pathlib import Path

LEASE_SECONDS = 300.0
HEARTBEAT_SECONDS = 30.0

log = logging.getLogger("taskexp.storage")


@lru_cache(maxsize=1)
def host_name() -> str:
    return socket.gethostname()


def process_start_token(pid: int) -> str | None:
    """Start time of process ``pid`` in clock ticks since boot (Linux ``/proc``), or ``None`` where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # the command name may contain spaces and brackets
    return fields[19] if len(fields) > 19 else None  # field 22 of stat(5); fields[0] is field 3


def _is_zombie(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].startswith(("Z", "X"))


def pid_alive(pid: int, started: str | None = None) -> bool:
    """Whether process ``pid`` of this host runs (and is the one that started at ``started``)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by someone else
    if _is_zombie(pid):
        return False
    return started is None or process_start_token(pid) in (None, started)


@dataclass(frozen=True)
class Owner:
    """The identity a process writes into the rows of the jobs it runs."""

    host: str
    pid: int
    started: str | None

    @classmethod
    def current(cls) -> Owner:
        pid = os.getpid()  # not cached: a forked child is another owner
        return cls(host_name(), pid, process_start_token(pid))

    def alive(self) -> bool | None:
        """``True``/``False`` for an owner on this host; ``None`` (unknown) for another host."""
        if self.host != host_name():
            return None
        return pid_alive(self.pid, self.started)

    def describe(self) -> str:
        return f"pid {self.pid} on {self.host}"


def lease_expired(heartbeat_at: datetime | None, now: datetime, lease_seconds: float = LEASE_SECONDS) -> bool:
    return heartbeat_at is None or now - heartbeat_at > timedelta(seconds=lease_seconds)


def owner_gone(host: str | None, pid: int | None, started: str | None, heartbeat_at: datetime | None,
               now: datetime, lease_seconds: float = LEASE_SECONDS) -> bool:
    """Whether a ``running`` row with this owner and heartbeat may be reclaimed (see the module docstring)."""
    if host is None or pid is None:
        return True
    alive = Owner(host, pid, started).alive()
    if alive is False:
        return True
    return lease_expired(heartbeat_at, now, lease_seconds)


class Heartbeat:
    """A daemon thread that refreshes the lease of a set of jobs every ``interval`` seconds.

    :param beat: called with the job ids to refresh (``Database.heartbeat``); its errors are
        logged, never raised (a missed beat only shortens the lease).
    """

    def __init__(self, beat: Callable[[list[int]], object], job_ids: Iterable[int] = (),
                 interval: float = HEARTBEAT_SECONDS):
        self._beat, self._interval = beat, interval
        self._ids: set[int] = set(job_ids)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="taskexp-heartbeat", daemon=True)

    def add(self, job_id: int) -> None:
        with self._lock:
            self._ids.add(job_id)

    def discard(self, job_id: int) -> None:
        with self._lock:
            self._ids.discard(job_id)

    def _run(self) -> None:
        while not self._stop.wait(self._interval):
            with self._lock:
                ids = sorted(self._ids)
            if not ids:
                continue
            try:
                self._beat(ids)
            except Exception as exc:  # never let a heartbeat kill the run it guards
                log.warning("heartbeat of jobs %s failed: %s", ids, exc)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
