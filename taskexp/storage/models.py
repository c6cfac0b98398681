"""ORM tables of the results database, schema version 2.

* ``meta``: key/value pairs, among them ``schema_version``. An SQLite file of schema 2 also
  carries :data:`APPLICATION_ID` in its header (``PRAGMA application_id``).
* ``jobs``: one row per measurement or learning run: its kind, full configuration (JSON),
  the configuration hash ``key`` with an ``attempt`` counter (``UNIQUE(key, attempt)``: a plain
  run of a configuration is attempt 0, each ``--force`` adds the next attempt), the columns
  reports filter on (``kind``, ``env``, ``method``, ``status``, ``seed``), times, the lease of
  the process that runs it (``owner_host``, ``owner_pid``, ``owner_started``, ``heartbeat_at``),
  package versions and git commit.
* ``results``: result rows of a job, each a JSON object tagged with a ``kind`` (``entropy``,
  ``eval``, ``curve``, ``train_curve``, ``summary``, ...), so later job kinds need no schema
  change. A learning curve is ONE ``curve`` row of arrays (schema 1 stored one row per point).
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, DateTime, ForeignKey, Index, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

SCHEMA_VERSION = 2
#: ``PRAGMA application_id`` of a taskexp SQLite database ("TSKX"); schema 1 files have 0.
APPLICATION_ID = 0x54534B58
STATUSES = ("pending", "running", "done", "failed")


class Base(DeclarativeBase):
    pass


class Meta(Base):
    __tablename__ = "meta"

    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class Job(Base):
    """A unit of work and its provenance. ``status`` is ``pending``, ``running``, ``done`` or ``failed``.

    A ``running`` job belongs to the process named by ``owner_host``/``owner_pid`` (with
    ``owner_started``, the process' start time, against pid reuse) for as long as its
    ``heartbeat_at`` is younger than the lease (:data:`taskexp.storage.lease.LEASE_SECONDS`).
    """

    __tablename__ = "jobs"
    __table_args__ = (
        UniqueConstraint("key", "attempt", name="uq_jobs_key_attempt"),
        Index("ix_jobs_kind_status", "kind", "status"),
        Index("ix_jobs_kind_env_method", "kind", "env", "method"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    key: Mapped[str] = mapped_column(String(64))
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    env: Mapped[str | None] = mapped_column(String(64), nullable=True)
    method: Mapped[str | None] = mapped_column(String(32), nullable=True)
    config: Mapped[dict] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(16), index=True, default="pending")
    seed: Mapped[int | None] = mapped_column(Integer, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime)
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    owner_host: Mapped[str | None] = mapped_column(String(255), nullable=True)
    owner_pid: Mapped[int | None] = mapped_column(Integer, nullable=True)
    owner_started: Mapped[str | None] = mapped_column(String(32), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    versions: Mapped[dict] = mapped_column(JSON, default=dict)
    git_commit: Mapped[str | None] = mapped_column(String(64), nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)

    results: Mapped[list[Result]] = relationship(back_populates="job", cascade="all, delete-orphan",
                                                 order_by="Result.id")


class Result(Base):
    """One result row of a job."""

    __tablename__ = "results"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id"), index=True)
    kind: Mapped[str] = mapped_column(String(32), index=True)
    data: Mapped[dict] = mapped_column(JSON)

    job: Mapped[Job] = relationship(back_populates="results")
