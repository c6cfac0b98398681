"""Opening the results database and the operations every command uses.

The location is ``--db`` (a path or an SQLAlchemy URL), else ``$TASKEXP_DB``, else
``results/taskexp.sqlite`` under the working directory.

**Which files are used.** A file is taskexp's if it is new or empty, or carries taskexp's
``meta.schema_version`` (schema 2 also its ``PRAGMA application_id``); anything else (another
application's SQLite file, a file that is not SQLite) is refused in one line and left
untouched. A database of a newer schema is refused; one of schema 1 is migrated in place,
after a byte copy to ``<name>.schema1-backup.sqlite`` beside it, when it is opened for
writing, and read from a migrated temporary copy when it is opened read-only. Every open
runs ``PRAGMA quick_check`` and refuses a damaged file. Read-only opens (``create=False``)
never create, change, checkpoint or delete a file, the ``-wal``/``-shm`` beside it included: they
connect through :func:`~taskexp.storage.migrations.read_only_uri` (``immutable=1`` for a closed
WAL database, ``mode=ro&readonly_shm=1`` beside a live or hot WAL, a temporary recovered copy for
a ``-wal`` without its ``-shm``), also in read-only folders. ``--db ''`` is an error, and a path
that exists but is not a regular file (a directory, ``/dev/null``, a fifo) is refused.

**Concurrency.** New SQLite files use WAL (readers never wait for the writer); every write
transaction starts with ``BEGIN IMMEDIATE``; a write that finds the database locked is retried
with exponential backoff for :attr:`Database.lock_timeout` seconds (default 120,
``$TASKEXP_DB_LOCK_TIMEOUT``) before :class:`DatabaseLockedError` is raised. A plain job
key is unique (attempt 0; ``--force`` adds the next attempt beside the old ones); jobs are
inserted with ``INSERT … ON CONFLICT DO NOTHING``; a job is claimed by one conditional
``UPDATE`` (see :meth:`Database.claim_job` and :mod:`taskexp.storage.lease`); finishing a
job that is already done is refused. Readers take the newest finished job per key.
"""

from __future__ import annotations

import json
import logging
import os
import random
import shutil
import sqlite3
import time
import weakref
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress
from datetime import UTC, datetime
from enum import StrEnum
from functools import partial
from pathlib import Path
from typing import TypeVar, cast

from sqlalchemy import Table, create_engine, event, func, inspect, select, text, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.engine import CursorResult, Engine, make_url
from sqlalchemy.exc import ArgumentError, IntegrityError, OperationalError, SQLAlchemyError
from sqlalchemy.orm import Session, selectinload, sessionmaker
from sqlalchemy.pool import StaticPool

from taskexp.errors import TaskexpError
from taskexp.storage.artifacts import BLOB, ArtifactStore, store_folder
from taskexp.storage.artifacts import ENV_VAR as ARTIFACTS_VAR
from taskexp.storage.errors import (DamagedDatabaseError, DatabaseLockedError, DatabaseRefusedError, JobStateError,
                                    MissingDatabaseError)
from taskexp.storage.lease import LEASE_SECONDS, Owner, owner_gone
from taskexp.storage.migrations import (Inspection, connect_read_only, inspect_file, merge_curve_rows, migrated_copy,
                                        read_only_uri, recovered_copy, upgrade_in_place)
from taskexp.storage.models import APPLICATION_ID, SCHEMA_VERSION, Base, Job, Meta, Result
from taskexp.storage.provenance import PROVENANCE, config_key, git_commit, package_versions

DEFAULT_PATH = Path("results") / "taskexp.sqlite"
ENV_VAR = "TASKEXP_DB"
LOCK_TIMEOUT_VAR = "TASKEXP_DB_LOCK_TIMEOUT"
DEFAULT_LOCK_TIMEOUT = 120.0
BUSY_TIMEOUT_MS = 2000  # SQLite's own wait per attempt, inside the backoff loop
FILTER_COLUMNS = ("env", "method", "seed", "key")  # what latest_results(**filters) may filter on
CHUNK = 500  # keys per IN (...) query

T = TypeVar("T")
JOBS = cast(Table, Job.__table__)
log = logging.getLogger("taskexp.storage")


def default_database_url() -> str:
    return f"sqlite:///{DEFAULT_PATH}"


def resolve_database_url(location: str | None = None) -> str:
    """Turn ``--db`` / ``$TASKEXP_DB`` / the default into an SQLAlchemy URL.

    :raises TaskexpError: for an empty or blank ``location`` (given, but naming nothing: never the default).
    """
    if location is not None and not location.strip():
        raise TaskexpError(f"--db must name a database (a path or an SQLAlchemy URL), got {location!r}")
    location = location or os.environ.get(ENV_VAR) or str(DEFAULT_PATH)
    if "://" in location:
        return location
    return f"sqlite:///{Path(location).expanduser()}"


def now() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


def default_lock_timeout() -> float:
    """``$TASKEXP_DB_LOCK_TIMEOUT`` (seconds), else :data:`DEFAULT_LOCK_TIMEOUT`."""
    text = os.environ.get(LOCK_TIMEOUT_VAR)
    if not text:
        return DEFAULT_LOCK_TIMEOUT
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0 <= value < float("inf"):
        raise TaskexpError(f"${LOCK_TIMEOUT_VAR} must be a number of seconds >= 0, got {text!r}")
    return value


class Claim(StrEnum):
    """Outcome of :meth:`Database.claim_job`."""

    CLAIMED = "claimed"  # this process runs the job now
    DONE = "done"  # finished (by someone else)
    FAILED = "failed"  # failed after the caller's ``failed_before``: not retried by this caller
    HELD = "held"  # running in another live process
    MISSING = "missing"


def _reason(exc: SQLAlchemyError) -> str:
    orig = getattr(exc, "orig", None)
    return str(orig) if orig is not None else str(exc).splitlines()[0]


def _changed(session: Session, statement) -> int:
    """Rows changed by an UPDATE."""
    return cast(CursorResult, session.execute(statement)).rowcount


def _is_locked(exc: OperationalError) -> bool:
    text = _reason(exc).lower()
    return "locked" in text or "busy" in text


class Database:
    """A results database.

    :param location: path or SQLAlchemy URL (see module docstring).
    :param create: create the file, its folder and the tables if missing (else a missing or
        empty database raises :class:`MissingDatabaseError`).
    :param readonly: only read (default: ``not create``); nothing is created or changed.
    :param lock_timeout: seconds a locked database is retried before giving up (default
        ``$TASKEXP_DB_LOCK_TIMEOUT``, else 120).
    """

    def __init__(self, location: str | None = None, create: bool = True, readonly: bool | None = None,
                 lock_timeout: float | None = None):
        self.url = resolve_database_url(location)
        self.readonly = (not create) if readonly is None else readonly
        self.lock_timeout = default_lock_timeout() if lock_timeout is None else float(lock_timeout)
        self.path: Path | None = None
        self.backup: Path | None = None  # written by a schema migration in place
        self._owner = Owner.current()
        try:
            url = make_url(self.url)
        except ArgumentError as exc:
            raise TaskexpError(f"cannot parse database URL {self.url!r}: {exc}") from None
        self._sqlite = url.get_backend_name() == "sqlite"
        temporary: Path | None = None
        new = False
        engine_options: dict = {}
        if self._sqlite and url.database not in (None, "", ":memory:"):
            self.path = Path(url.database)
            target, new = self._open_sqlite_file(self.path, create)
            if target != self.path:
                temporary = target.parent
            url = url.set(database=str(target))
            if self.readonly:  # never mode=rw: see taskexp.storage.migrations.read_only_uri
                engine_options = {"creator": partial(connect_read_only, target)}
        elif self._sqlite:
            new, engine_options = True, {"poolclass": StaticPool}
        try:
            self.engine: Engine = create_engine(url, **engine_options)
        except (ArgumentError, ImportError, SQLAlchemyError) as exc:
            raise TaskexpError(f"cannot open database {self.url}: {exc}") from None
        if self._sqlite:  # (functions, not bound methods: no reference cycle, so the engine closes with us)
            busy_ms = int(min(BUSY_TIMEOUT_MS, self.lock_timeout * 1000))
            event.listen(self.engine, "connect", partial(_sqlite_connect, busy_ms=busy_ms, readonly=self.readonly))
            event.listen(self.engine, "begin", _sqlite_begin)
        self._finalizer = weakref.finalize(self, _release, self.engine, temporary)
        self._reader = sessionmaker(self.engine, expire_on_commit=False)
        self._writer = sessionmaker(self.engine.execution_options(taskexp_write=True), expire_on_commit=False)
        if not self._sqlite:
            new = self._check_other_backend()
        if new:
            self._create_schema()

    # --- opening ------------------------------------------------------------------------

    def _open_sqlite_file(self, path: Path, create: bool) -> tuple[Path, bool]:
        """The file to connect to (the database, or a temporary copy: migrated, or with its ``-wal`` applied
        where a read-only open cannot read it in place) and whether it is new."""
        found = _inspect(path)
        if found.state == "taskexp" and self.readonly and read_only_uri(path) is None:
            try:
                copy = recovered_copy(path)
            except (OSError, sqlite3.Error) as exc:
                raise TaskexpError(f"cannot read database {path} with its write-ahead log: {exc}") from None
            try:
                return self._open_existing(copy, found.version or 0, shown=path), False
            finally:
                if found.version != SCHEMA_VERSION:  # (a migrated copy was made from the copy)
                    shutil.rmtree(copy.parent, ignore_errors=True)
        if found.state != "taskexp":
            if self.readonly or not create:
                raise MissingDatabaseError(f"no database at {path}" if found.state == "missing"
                                           else f"database {path} is empty (no taskexp tables yet)")
            if found.state == "missing":
                try:
                    path.parent.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise TaskexpError(f"cannot create database folder {path.parent}: {exc.strerror}") from None
            _check_folder_writable(path)
            return path, True
        return self._open_existing(path, found.version or 0), False

    def _open_existing(self, path: Path, version: int, shown: Path | None = None) -> Path:
        """Refuse a newer schema, migrate an older one (in place, or a temporary copy when read-only).

        :param shown: the database's own path where ``path`` is a temporary copy of it (for messages).
        """
        if version > SCHEMA_VERSION:
            raise DatabaseRefusedError(
                f"database {shown or path} has schema version {version}, newer than this taskexp supports "
                f"({SCHEMA_VERSION}); upgrade taskexp to read it")
        if not self.readonly:
            if not os.access(path, os.W_OK):
                raise TaskexpError(f"database {path} is not writable")
            _check_folder_writable(path)
        if version < SCHEMA_VERSION:
            if self.readonly:
                return migrated_copy(path, version)
            try:
                self.backup = upgrade_in_place(path, self.lock_timeout)
            except OSError as exc:
                raise TaskexpError(f"cannot migrate database {path}: {exc.strerror or exc}") from None
            except sqlite3.OperationalError as exc:
                raise DatabaseLockedError(f"cannot migrate database {path}: {exc}") from None
            if self.backup is not None:
                log.warning("migrated %s from schema %d to %d; the old file is kept as %s", path, version,
                            SCHEMA_VERSION, self.backup)
        return path

    def _check_other_backend(self) -> bool:
        """Ownership and version for a non-SQLite URL (no migrations there); whether it is new."""
        try:
            tables = set(inspect(self.engine).get_table_names())
            if not tables:
                if self.readonly:
                    raise MissingDatabaseError(f"database {self.url} has no taskexp tables yet")
                return True
            version = None
            if "meta" in tables:
                with self._reader() as session:
                    stored = session.get(Meta, "schema_version")
                    version = int(stored.value) if stored is not None and stored.value.isdigit() else None
        except SQLAlchemyError as exc:
            raise TaskexpError(f"cannot use database {self.url}: {_reason(exc)}") from None
        if version is None:
            raise DatabaseRefusedError(f"{self.url} is not a taskexp database; choose another --db")
        if version != SCHEMA_VERSION:
            raise DatabaseRefusedError(f"database {self.url} has schema version {version}; this taskexp reads "
                                       f"{SCHEMA_VERSION} and migrates SQLite files only")
        return False

    def _create_schema(self) -> None:
        if self.readonly:
            return

        def create(session: Session) -> None:
            tables = set(inspect(session.connection()).get_table_names())
            if tables and not {"meta", "jobs", "results"} <= tables:  # someone else's tables appeared meanwhile
                raise DatabaseRefusedError(f"{self.url} is not a taskexp database; choose another --db")
            Base.metadata.create_all(session.connection())
            if session.get(Meta, "schema_version") is None:
                session.add(Meta(key="schema_version", value=str(SCHEMA_VERSION)))
            if self._sqlite:
                session.execute(text(f"PRAGMA application_id = {APPLICATION_ID}"))

        self._run(create, write=True)
        if self.path is not None:
            connection = self.engine.raw_connection()
            try:
                driver = cast(sqlite3.Connection, connection.driver_connection)
                driver.execute("PRAGMA journal_mode=WAL").fetchall()
                for _ in range(3):  # so that the file itself shows a taskexp database at once (best effort)
                    with suppress(sqlite3.OperationalError):
                        driver.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchall()
                        break
            finally:
                connection.close()

    def close(self) -> None:
        """Release connections (and a temporary migrated copy)."""
        self._finalizer()

    # --- transactions ---------------------------------------------------------------------

    def _run(self, work: Callable[[Session], T], write: bool = False) -> T:
        """Run ``work`` in one transaction, retrying a locked database with exponential backoff."""
        if write and self.readonly:
            raise TaskexpError(f"database {self.url} was opened read-only")
        deadline = time.monotonic() + self.lock_timeout
        delay = 0.05
        while True:
            try:
                with (self._writer if write else self._reader).begin() as session:
                    return work(session)
            except OperationalError as exc:
                if not _is_locked(exc):
                    raise self._error(exc) from None
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DatabaseLockedError(
                        f"database {self.url} is locked by another process (gave up after {self.lock_timeout:g} s; "
                        f"${LOCK_TIMEOUT_VAR} sets how long to wait)") from None
                time.sleep(min(left, delay * random.uniform(0.5, 1.0)))
                delay = min(2 * delay, 5.0)
            except json.JSONDecodeError as exc:
                raise DamagedDatabaseError(f"database {self.url} holds unreadable JSON ({exc}); "
                                           "restore it from a backup") from None
            except SQLAlchemyError as exc:
                raise self._error(exc) from None

    def _error(self, exc: SQLAlchemyError) -> TaskexpError:
        reason = _reason(exc)
        if "malformed" in reason or "not a database" in reason:
            return DamagedDatabaseError(f"database {self.url} is damaged ({reason}); restore it from a backup")
        return TaskexpError(f"database error ({self.url}): {reason}")

    @contextmanager
    def session(self) -> Iterator[Session]:
        """A read transaction (no retry); errors become :class:`TaskexpError`."""
        try:
            with self._reader.begin() as session:
                yield session
        except SQLAlchemyError as exc:
            raise self._error(exc) from None

    # --- reading ----------------------------------------------------------------------------

    def jobs(self, kind: str | None = None, status: str | None = None) -> list[Job]:
        """Jobs (oldest first), optionally filtered by kind and status."""
        query = select(Job).order_by(Job.id)
        if kind:
            query = query.where(Job.kind == kind)
        if status:
            query = query.where(Job.status == status)
        return self._run(lambda session: list(session.scalars(query)))

    def job_states(self, job_ids: Iterable[int]) -> dict[int, Job]:
        """The current rows of these jobs."""
        ids = list(job_ids)
        return self._run(lambda session: {job.id: job for chunk in _chunks(ids)
                                          for job in session.scalars(select(Job).where(Job.id.in_(chunk)))})

    def job(self, job_id: int) -> Job | None:
        """The job with this id, with its results loaded (``None`` if there is none)."""
        query = select(Job).options(selectinload(Job.results)).where(Job.id == job_id)
        return self._run(lambda session: session.scalars(query).first())

    def find_done(self, key: str) -> Job | None:
        """Newest finished job with this configuration key, with its results loaded."""
        query = (select(Job).options(selectinload(Job.results)).where(Job.key == key, Job.status == "done")
                 .order_by(Job.id.desc()).limit(1))
        return self._run(lambda session: session.scalars(query).first())

    def current_jobs(self, keys: Iterable[str]) -> dict[str, Job]:
        """Per key: its newest finished job, else its newest attempt (keys without a job are absent)."""
        keys = list(dict.fromkeys(keys))

        def read(session: Session) -> dict[str, Job]:
            best: dict[str, Job] = {}
            for chunk in _chunks(keys):
                for job in session.scalars(select(Job).where(Job.key.in_(chunk)).order_by(Job.attempt)):
                    current = best.get(job.key)
                    if current is None or job.status == "done" or current.status != "done":
                        best[job.key] = job
            return best

        return self._run(read)

    def latest_results(self, kind: str, result_kind: str | None = None, **filters) -> list[tuple[Job, Result]]:
        """``(job, result)`` rows of the newest finished job per configuration key, for jobs of ``kind``.

        :param result_kind: only result rows of this kind (``eval``, ``curve``, ``entropy``, ...).
        :param filters: equality filters on the job columns ``env``, ``method``, ``seed``, ``key``.
        """
        unknown = set(filters) - set(FILTER_COLUMNS)
        if unknown:
            raise TaskexpError(f"cannot filter jobs by {', '.join(sorted(unknown))}; use {', '.join(FILTER_COLUMNS)}")
        conditions = [Job.kind == kind, Job.status == "done"]
        conditions += [getattr(Job, name).is_(None) if value is None else getattr(Job, name) == value
                       for name, value in filters.items()]
        newest = select(func.max(Job.id)).where(*conditions).group_by(Job.key)
        query = select(Job, Result).join(Result).where(Job.id.in_(newest)).order_by(Job.id, Result.id)
        if result_kind:
            query = query.where(Result.kind == result_kind)
        return self._run(lambda session: [(job, result) for job, result in session.execute(query)])

    def is_stale(self, job: Job, at: datetime | None = None) -> bool:
        """Whether a ``running`` job's owner is gone or its lease expired (the next writer reclaims it)."""
        return job.status == "running" and owner_gone(job.owner_host, job.owner_pid, job.owner_started,
                                                      job.heartbeat_at, at or now(), LEASE_SECONDS)

    # --- writing ----------------------------------------------------------------------------

    def _job_row(self, config: dict, seed: int | None, attempt: int, status: str) -> dict:
        created = now()
        row = {"kind": config["kind"], "key": config_key(config), "attempt": attempt, "env": config.get("env"),
               "method": config.get("method"), "config": config, "status": status,
               "seed": config.get("seed") if seed is None else seed, "created_at": created,
               "versions": package_versions(), "git_commit": git_commit()}
        if status == "running":
            row.update(self._owner_values(created))
        return row

    def _owner_values(self, at: datetime) -> dict:
        return {"owner_host": self._owner.host, "owner_pid": self._owner.pid, "owner_started": self._owner.started,
                "heartbeat_at": at, "started_at": at}

    def _insert_ignore(self, session: Session, rows: list[dict]) -> None:
        """``INSERT … ON CONFLICT (key, attempt) DO NOTHING``."""
        if not rows:
            return
        dialect = session.get_bind().dialect.name
        if dialect in ("sqlite", "postgresql"):
            insert = (sqlite.insert if dialect == "sqlite" else postgresql.insert)(JOBS)
            session.execute(insert.on_conflict_do_nothing(index_elements=["key", "attempt"]), rows)
            return
        for row in rows:  # other backends: one savepoint per row
            try:
                with session.begin_nested():
                    session.execute(JOBS.insert(), [row])
            except IntegrityError:
                pass

    def ensure_jobs(self, configs: list[dict]) -> dict[str, Job]:
        """Record every configuration without a job as ``pending`` (attempt 0); then :meth:`current_jobs`."""
        rows = list({row["key"]: row for row in (self._job_row(c, None, 0, "pending") for c in configs)}.values())

        def insert(session: Session) -> None:
            for chunk in _chunks(rows):
                self._insert_ignore(session, chunk)

        self._run(insert, write=True)
        return self.current_jobs(row["key"] for row in rows)

    def ensure_job(self, config: dict, seed: int | None = None) -> Job:
        """The job of ``config`` (recorded if missing): its newest finished one, with results, else its newest try."""
        row = self._job_row(config, seed, 0, "pending")

        def work(session: Session) -> Job:
            self._insert_ignore(session, [row])
            query = select(Job).options(selectinload(Job.results)).where(Job.key == row["key"])
            jobs = list(session.scalars(query.order_by(Job.attempt)))
            done = [job for job in jobs if job.status == "done"]
            return (done or jobs)[-1]

        return self._run(work, write=True)

    def add_job(self, config: dict, seed: int | None = None, status: str = "pending") -> int:
        """Record a job if its key has none (``pending``; ``running`` also claims it); returns its id."""
        job = self.ensure_job(config, seed)
        if status == "running":
            self.mark_running(job.id)
        return job.id

    def start_job(self, config: dict, seed: int | None = None, force: bool = False) -> int:
        """Claim the job of ``config`` for this process (``force``: a new attempt beside the old ones); its id."""
        if not force:
            return self.add_job(config, seed, status="running")

        def work(session: Session) -> int:
            key = config_key(config)
            last = session.scalar(select(func.max(Job.attempt)).where(Job.key == key))
            job = Job(**self._job_row(config, seed, 0 if last is None else last + 1, "running"))
            session.add(job)
            session.flush()
            return job.id

        return self._run(work, write=True)

    def claim_job(self, job_id: int, failed_before: datetime | None = None) -> Claim:
        """Make this process the owner of a job, atomically.

        Claimable: ``pending``; ``failed`` (only if it failed at or before ``failed_before``,
        where given); ``running`` whose owner is gone or whose lease expired (see
        :mod:`taskexp.storage.lease`). The row is changed by one ``UPDATE`` conditional on the
        status, owner and heartbeat just read, checked by its row count.
        """
        at = now()

        def work(session: Session) -> Claim:
            job = session.get(Job, job_id)
            if job is None:
                return Claim.MISSING
            if job.status == "done":
                return Claim.DONE
            if (job.status == "failed" and failed_before is not None and job.finished_at is not None
                    and job.finished_at > failed_before):
                return Claim.FAILED
            if job.status == "running":
                if (job.owner_host, job.owner_pid) == (self._owner.host, self._owner.pid):
                    return Claim.CLAIMED
                if not owner_gone(job.owner_host, job.owner_pid, job.owner_started, job.heartbeat_at, at):
                    return Claim.HELD
            claim = (update(Job).where(Job.id == job_id, Job.status == job.status,
                                       Job.owner_pid.is_not_distinct_from(job.owner_pid),
                                       Job.heartbeat_at.is_not_distinct_from(job.heartbeat_at))
                     .values(status="running", error=None, finished_at=None, **self._owner_values(at)))
            claimed = _changed(session, claim)
            return Claim.CLAIMED if claimed == 1 else Claim.HELD

        return self._run(work, write=True)

    def mark_running(self, job_id: int) -> None:
        """Claim a job or raise :class:`JobStateError`."""
        claim = self.claim_job(job_id)
        if claim is not Claim.CLAIMED:
            raise JobStateError(f"job {job_id} cannot be started: {claim.value}")

    def heartbeat(self, job_ids: Iterable[int]) -> int:
        """Refresh the lease of this process' running jobs among ``job_ids``; how many were refreshed."""
        ids = list(job_ids)

        def work(session: Session) -> int:
            return sum(_changed(session, update(Job).where(
                Job.id.in_(chunk), Job.status == "running", Job.owner_host == self._owner.host,
                Job.owner_pid == self._owner.pid).values(heartbeat_at=now())) for chunk in _chunks(ids))

        return self._run(work, write=True)

    @property
    def artifacts(self) -> ArtifactStore | None:
        """The artifact store beside this database (:mod:`taskexp.storage.artifacts`), ``None`` where it has none."""
        folder = store_folder(self.path)
        return None if folder is None else ArtifactStore(folder)

    def finish_job(self, job_id: int, results: list[tuple[str, dict]], artifacts: bool = True) -> None:
        """Store ``(kind, data)`` result rows and mark the job done, in one transaction.

        Per-point ``curve`` rows are merged into one row of arrays. Rows that carry an artifact's bytes
        (a trained policy, :data:`~taskexp.storage.artifacts.BLOB`) have them written to :attr:`artifacts`
        first and are stored without them; ``artifacts=False`` (``--no-save-policy``) drops such rows, as
        does a database without a store (with a warning). A ``provenance`` row (the machine that ran the job,
        :data:`~taskexp.storage.provenance.PROVENANCE`) is no result: it goes to ``versions["machine"]``. A job
        that is already done is refused (:class:`JobStateError`) and nothing is appended.
        """
        machine = next((data for kind, data in results if kind == PROVENANCE), None)
        rows = self._store_artifacts(merge_curve_rows([row for row in results if row[0] != PROVENANCE]), artifacts)

        def work(session: Session) -> None:
            values: dict = {"status": "done", "finished_at": now(), "error": None}
            if machine is not None:
                stored = session.get(Job, job_id)
                values["versions"] = {**((stored.versions or {}) if stored is not None else {}), "machine": machine}
            done = _changed(session, update(Job).where(Job.id == job_id, Job.status != "done").values(**values))
            if done != 1:
                raise self._not_changed(session, job_id, "its new results were not stored")
            session.add_all(Result(job_id=job_id, kind=kind, data=data) for kind, data in rows)

        self._run(work, write=True)

    def _store_artifacts(self, rows: list[tuple[str, dict]], save: bool) -> list[tuple[str, dict]]:
        """``rows`` with in-flight artifact bytes written to the store (or their rows dropped)."""
        if not any(BLOB in data for _, data in rows):
            return rows
        store = self.artifacts if save else None
        if save and store is None:
            log.warning("%s has no artifact store (set $%s to a folder); the policy is not stored", self.url,
                        ARTIFACTS_VAR)
        kept = []
        for kind, data in rows:
            if BLOB not in data:
                kept.append((kind, data))
            elif store is not None:
                store.put(data[BLOB])
                kept.append((kind, {key: value for key, value in data.items() if key != BLOB}))
        return kept

    def _not_changed(self, session: Session, job_id: int, what: str) -> JobStateError:
        job = session.get(Job, job_id)
        if job is None:
            return JobStateError(f"no job {job_id} in {self.url}")
        holder = f" by pid {job.owner_pid} on {job.owner_host}" if job.status == "running" else ""
        return JobStateError(f"job {job_id} is already {job.status}{holder}; {what}")

    def _unless_held_elsewhere(self):
        """Condition: not ``done``, and not ``running`` in another process."""
        return (Job.status != "done") & ((Job.status != "running") | Job.owner_pid.is_(None)
                                         | ((Job.owner_host == self._owner.host) & (Job.owner_pid == self._owner.pid)))

    def fail_job(self, job_id: int, error: str) -> None:
        """Mark a job failed (refused for a done job or one running in another process)."""
        def work(session: Session) -> None:
            failed = _changed(session, update(Job).where(Job.id == job_id, self._unless_held_elsewhere())
                              .values(status="failed", finished_at=now(), error=error))
            if failed != 1:
                raise self._not_changed(session, job_id, "it was not marked failed")

        self._run(work, write=True)

    def requeue_job(self, job_id: int, reason: str) -> None:
        """Put an interrupted job of this process back to ``pending`` (its partial work is discarded)."""
        def work(session: Session) -> None:
            session.execute(update(Job).where(Job.id == job_id, self._unless_held_elsewhere())
                            .values(status="pending", error=reason, owner_host=None, owner_pid=None,
                                    owner_started=None, heartbeat_at=None))

        self._run(work, write=True)


def _check_folder_writable(path: Path) -> None:
    """Writers need the folder: SQLite creates the ``-wal``/``-shm`` (and ``-journal``) files beside the database."""
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise TaskexpError(f"cannot write database {path}: its folder {path.parent} is not writable (SQLite creates "
                           f"its -wal and -shm files beside the database); read-only commands can still read it")


def _inspect(path: Path) -> Inspection:
    """:func:`inspect_file`, with file-system errors as one-line :class:`TaskexpError`.

    A path that exists but is not a regular file (a directory, a device such as ``/dev/null``, a fifo)
    is refused before anything opens it.
    """
    try:
        if path.is_dir():
            raise TaskexpError(f"database path {path} is a directory")
        if path.exists() and not path.is_file():
            raise TaskexpError(f"database path {path} is not a regular file (a device, fifo or socket); "
                               "choose another --db")
        if path.exists() and not os.access(path, os.R_OK):
            raise TaskexpError(f"database {path} is not readable")
        return inspect_file(path)
    except OSError as exc:
        raise TaskexpError(f"cannot open database {path}: {exc.strerror or exc}") from None


def _sqlite_connect(dbapi_connection, _record, busy_ms: int, readonly: bool) -> None:
    dbapi_connection.isolation_level = None  # transactions are begun by _sqlite_begin
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute(f"PRAGMA busy_timeout={busy_ms}")
    if readonly:
        cursor.execute("PRAGMA query_only=ON")
    cursor.close()


def _sqlite_begin(connection) -> None:
    connection.exec_driver_sql("BEGIN IMMEDIATE" if connection.get_execution_options().get("taskexp_write")
                               else "BEGIN")


def _chunks(items: list, size: int = CHUNK) -> Iterator[list]:
    for start in range(0, len(items), size):
        yield items[start:start + size]


def _release(engine: Engine, temporary: Path | None) -> None:
    engine.dispose()
    if temporary is not None:
        shutil.rmtree(temporary, ignore_errors=True)

