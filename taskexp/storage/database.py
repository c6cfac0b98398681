"""Opening the results database and the operations every command uses.

The location is ``--db`` (a path or an SQLAlchemy URL), else ``$TASKEXP_DB``, else
``results/taskexp.sqlite`` under the working directory.

Nothing stored is overwritten: a re-run of an identical configuration reuses the stored
job, ``force`` adds a new job next to the old one (readers take the newest finished job
per key), and a database of a newer schema version is refused.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

from sqlalchemy import create_engine, event, select
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from taskexp.errors import TaskexpError
from taskexp.storage.models import SCHEMA_VERSION, Base, Job, Meta, Result
from taskexp.storage.provenance import config_key, git_commit, package_versions

DEFAULT_PATH = Path("results") / "taskexp.sqlite"
ENV_VAR = "TASKEXP_DB"


def default_database_url() -> str:
    return f"sqlite:///{DEFAULT_PATH}"


def resolve_database_url(location: str | None = None) -> str:
    """Turn ``--db`` / ``$TASKEXP_DB`` / the default into an SQLAlchemy URL."""
    location = location or os.environ.get(ENV_VAR) or str(DEFAULT_PATH)
    if "://" in location:
        return location
    return f"sqlite:///{Path(location).expanduser()}"


def now() -> datetime:
    return datetime.now(timezone.utc).replace(tzinfo=None)


def _sqlite_pragmas(dbapi_connection, _record) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA busy_timeout=30000")
    cursor.close()


class Database:
    """A results database.

    :param location: path or SQLAlchemy URL (see module docstring).
    :param create: create the file, its folder and the tables if missing.
    """

    def __init__(self, location: str | None = None, create: bool = True):
        self.url = resolve_database_url(location)
        try:
            url = make_url(self.url)
        except ArgumentError as exc:
            raise TaskexpError(f"cannot parse database URL {self.url!r}: {exc}") from None
        if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
            path = Path(url.database)
            if path.is_dir():
                raise TaskexpError(f"database path {path} is a directory")
            if not path.exists() and not create:
                raise TaskexpError(f"no database at {path}")
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise TaskexpError(f"cannot create database folder {path.parent}: {exc.strerror}") from None
            if path.exists() and not os.access(path, os.R_OK):
                raise TaskexpError(f"database {path} is not readable")
        try:
            self.engine: Engine = create_engine(self.url)
        except (ArgumentError, ImportError, SQLAlchemyError) as exc:
            raise TaskexpError(f"cannot open database {self.url}: {exc}") from None
        if url.get_backend_name() == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)
        self._check_schema()

    def _check_schema(self) -> None:
        try:
            Base.metadata.create_all(self.engine)
            with self._sessions.begin() as session:
                stored = session.get(Meta, "schema_version")
                if stored is None:
                    session.add(Meta(key="schema_version", value=str(SCHEMA_VERSION)))
                    return
                version = int(stored.value) if stored.value.isdigit() else None
        except SQLAlchemyError as exc:
            reason = str(exc.orig) if getattr(exc, "orig", None) is not None else str(exc).splitlines()[0]
            raise TaskexpError(f"cannot use database {self.url}: {reason}") from None
        if version is None:
            raise TaskexpError(f"database {self.url} has an unreadable schema version {stored.value!r}")
        if version > SCHEMA_VERSION:
            raise TaskexpError(
                f"database {self.url} has schema version {version}, newer than this taskexp supports "
                f"({SCHEMA_VERSION}); upgrade taskexp to read it")

    @contextmanager
    def session(self) -> Iterator[Session]:
        """A transaction: committed on success, rolled back on error."""
        try:
            with self._sessions.begin() as session:
                yield session
        except SQLAlchemyError as exc:
            reason = str(exc.orig) if getattr(exc, "orig", None) is not None else str(exc).splitlines()[0]
            raise TaskexpError(f"database error ({self.url}): {reason}") from None

    # --- jobs -------------------------------------------------------------------------

    def find_done(self, key: str) -> Job | None:
        """Newest finished job with this configuration key, with its results loaded."""
        with self.session() as session:
            job = session.scalars(select(Job).where(Job.key == key, Job.status == "done")
                                  .order_by(Job.id.desc()).limit(1)).first()
            if job is not None:
                job.results  # noqa: B018 - load before the session closes
            return job

    def start_job(self, config: dict, seed: int | None = None) -> int:
        """Record a job as running (started now); returns its id."""
        return self.add_job(config, seed, status="running")

    def add_job(self, config: dict, seed: int | None = None, status: str = "pending") -> int:
        """Record a job (``pending`` unless told otherwise); returns its id."""
        with self.session() as session:
            created = now()
            job = Job(kind=config["kind"], key=config_key(config), config=config, status=status, seed=seed,
                      created_at=created, started_at=created if status == "running" else None,
                      versions=package_versions(), git_commit=git_commit())
            session.add(job)
            session.flush()
            return job.id

    def mark_running(self, job_id: int) -> None:
        with self.session() as session:
            job = session.get(Job, job_id)
            job.status, job.started_at, job.error = "running", now(), None

    def finish_job(self, job_id: int, results: list[tuple[str, dict]]) -> None:
        """Store ``(kind, data)`` result rows and mark the job done, in one transaction."""
        with self.session() as session:
            job = session.get(Job, job_id)
            session.add_all(Result(job_id=job_id, kind=kind, data=data) for kind, data in results)
            job.status, job.finished_at, job.error = "done", now(), None

    def requeue_job(self, job_id: int, reason: str) -> None:
        """Put an interrupted job back to ``pending`` (its partial work is discarded)."""
        with self.session() as session:
            job = session.get(Job, job_id)
            job.status, job.error = "pending", reason

    def fail_job(self, job_id: int, error: str) -> None:
        with self.session() as session:
            job = session.get(Job, job_id)
            job.status, job.finished_at, job.error = "failed", now(), error

    def jobs(self, kind: str | None = None, status: str | None = None) -> list[Job]:
        """Jobs (oldest first), optionally filtered by kind and status."""
        query = select(Job).order_by(Job.id)
        if kind:
            query = query.where(Job.kind == kind)
        if status:
            query = query.where(Job.status == status)
        with self.session() as session:
            return list(session.scalars(query))

    def latest_results(self, kind: str, result_kind: str | None = None) -> list[tuple[Job, Result]]:
        """Result rows of the newest finished job per configuration key, for jobs of ``kind``."""
        query = (select(Job, Result).join(Result).where(Job.kind == kind, Job.status == "done")
                 .order_by(Job.id, Result.id))
        if result_kind:
            query = query.where(Result.kind == result_kind)
        with self.session() as session:
            rows = [tuple(row) for row in session.execute(query)]
        newest = {}
        for job, _ in rows:
            newest[job.key] = max(newest.get(job.key, 0), job.id)
        return [(job, result) for job, result in rows if newest[job.key] == job.id]
