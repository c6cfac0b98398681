"""What an SQLite file is, whether it is healthy, and the versioned migrations of taskexp's schema.

A small module instead of Alembic: there is one migration so far, it must run on SQLite
(whose ``ALTER TABLE`` cannot add a table constraint, so the tables are rebuilt anyway), it
must also run on a temporary copy for read-only commands, and it needs SQLite-specific
steps (file backup under an exclusive lock, ``PRAGMA application_id``, WAL). Alembic would add
a dependency, a script folder and an environment file for that. Each migration is a function
``connection -> None`` in :data:`MIGRATIONS`, keyed by the version it upgrades from; it runs
inside the caller's exclusive transaction and writes the complete schema of the next version
(frozen here, so later changes to the ORM models do not change what an old migration does).

* :func:`inspect_file` tells a new/empty file from a taskexp database (of which version) and
  refuses anything else (not SQLite, another application's tables or ``application_id``, a
  "schema 1" whose tables lack schema 1's columns) without touching it; it also runs
  ``PRAGMA quick_check``. It reads through :func:`read_connection` (:func:`read_only_uri`),
  which creates, changes and deletes no file.
* :func:`upgrade_in_place` migrates a file, after copying it to a backup beside it.

The migrations run on SQLite's own connections; the database file is never opened otherwise
(closing another descriptor of it would drop this process' SQLite locks on it).
* :func:`migrated_copy` migrates a temporary copy (for commands that only read).
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import tempfile
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from taskexp.storage.errors import DamagedDatabaseError, DatabaseRefusedError
from taskexp.storage.models import APPLICATION_ID, SCHEMA_VERSION

V1_TABLES = {"meta", "jobs", "results"}
V1_JOB_COLUMNS = {"id", "kind", "key", "config", "status", "seed", "created_at", "started_at", "finished_at",
                  "versions", "git_commit", "error"}
V1_RESULT_COLUMNS = {"id", "job_id", "kind", "data"}
SCALAR_CURVE_FIELDS = ("episodes", "mode")  # the same for every point of a curve: stored once

# --- learning-curve rows -------------------------------------------------------------------


def curve_row(points: list[dict]) -> dict:
    """One ``curve`` row of arrays from per-point dicts (schema 1 stored one row per point).

    Fields that are the same for every point (``episodes``; ``mode``, always ``stochastic``)
    become scalars; ``mode`` is dropped when it is ``stochastic`` (the v2 curve is defined as
    the stochastic evaluation, DESIGN.md item 1). Every other field becomes an array, in step order.
    """
    points = sorted(points, key=lambda point: point["step"])
    names = list(dict.fromkeys(name for point in points for name in point))
    row: dict = {}
    for name in names:
        values = [point.get(name) for point in points]
        if name in SCALAR_CURVE_FIELDS and len(set(map(json.dumps, values))) == 1:
            if not (name == "mode" and values[0] == "stochastic"):
                row[name] = values[0]
        else:
            row[name] = values
    return row


def curve_points(data: dict) -> list[dict]:
    """Per-point dicts of a ``curve`` row: the inverse of :func:`curve_row` (a schema-1 point is returned as is)."""
    if not isinstance(data.get("step"), list):
        return [data]
    arrays = {name: values for name, values in data.items() if isinstance(values, list)}
    scalars = {name: value for name, value in data.items() if not isinstance(value, list)}
    return [{**scalars, **{name: values[i] for name, values in arrays.items()}} for i in range(len(data["step"]))]


def merge_curve_rows(rows: list[tuple[str, dict]]) -> list[tuple[str, dict]]:
    """Result rows with per-point ``curve`` rows merged into one row of arrays, at the first one's place."""
    points = [data for kind, data in rows if kind == "curve" and not isinstance(data.get("step"), list)]
    if not points:
        return rows
    merged: list[tuple[str, dict]] = []
    for kind, data in rows:
        if kind == "curve" and not isinstance(data.get("step"), list):
            if data is points[0]:
                merged.append(("curve", curve_row(points)))
        else:
            merged.append((kind, data))
    return merged


# --- inspection ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inspection:
    """What :func:`inspect_file` found: a missing or empty file, or a taskexp database of ``version``."""

    state: Literal["missing", "empty", "taskexp"]
    version: int | None = None
    wal: bool = False


def side_file(path: Path, suffix: str) -> Path:
    """SQLite's file ``<name><suffix>`` beside the database (``-wal``, ``-shm``, ``-journal``)."""
    return path.with_name(path.name + suffix)


def read_only_uri(path: Path) -> str | None:
    """An SQLite URI that reads ``path`` and writes, creates, checkpoints and deletes nothing.

    * a ``-wal`` with its ``-shm`` (a live writer, or one that was killed: a *hot* WAL):
      ``mode=ro&readonly_shm=1``: committed transactions in the WAL are read through the
      ``-shm`` index, which is only read (where no live process maintains it, SQLite builds a
      private index from the WAL in memory), so neither file is changed and nothing is
      checkpointed;
    * no ``-wal`` (or an empty one without ``-shm``): the file itself holds every committed
      transaction: ``immutable=1`` (a WAL database opened ``mode=ro`` would create the
      ``-wal``/``-shm`` files, and cannot be read at all where the folder is read-only);
      a ``-journal`` (a rollback-journal writer): ``mode=ro``, which takes SQLite's locks;
    * a non-empty ``-wal`` without ``-shm`` (left by a crash, or garbage): ``None``, SQLite
      cannot read it without creating the ``-shm``; read a :func:`recovered_copy` instead.
    """
    wal, shm = side_file(path, "-wal"), side_file(path, "-shm")
    base = f"file:{_uri_path(path)}"
    if wal.exists():
        if shm.exists():
            return f"{base}?mode=ro&readonly_shm=1"
        if wal.stat().st_size > 0:
            return None
    if side_file(path, "-journal").exists():
        return f"{base}?mode=ro"
    return f"{base}?immutable=1"


def connect_read_only(path: Path) -> sqlite3.Connection:
    """A connection by :func:`read_only_uri` (``immutable=1`` where that is ``None``), with ``PRAGMA query_only``."""
    uri = read_only_uri(path) or f"file:{_uri_path(path)}?immutable=1"
    connection = sqlite3.connect(uri, uri=True, isolation_level=None, check_same_thread=False)
    connection.execute("PRAGMA query_only=ON")
    return connection


def recovered_copy(path: Path) -> Path:
    """A temporary copy of the database at ``path`` with its ``-wal`` applied (or ignored where it is
    not a valid WAL, as SQLite does); the caller removes its folder. ``path`` and its side files are
    only read: the main file through SQLite's backup API (so that no other descriptor of it is
    closed), the ``-wal`` as bytes."""
    folder = Path(tempfile.mkdtemp(prefix="taskexp-recovered-"))
    target = folder / path.name
    try:
        with closing(sqlite3.connect(f"file:{_uri_path(path)}?immutable=1", uri=True)) as source, \
                closing(sqlite3.connect(target)) as copy:
            source.backup(copy)
        shutil.copyfile(side_file(path, "-wal"), side_file(target, "-wal"))
        with closing(sqlite3.connect(target, isolation_level=None)) as copy:  # recovers (or drops) the WAL
            copy.execute("SELECT count(*) FROM sqlite_master").fetchone()
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return target


@contextmanager
def read_connection(path: Path) -> Iterator[sqlite3.Connection]:
    """A connection that cannot write and creates, changes and deletes no file (:func:`read_only_uri`).

    Where SQLite cannot read the file so (a ``-wal`` without ``-shm``), it reads a
    :func:`recovered_copy`, removed afterwards. The file is never opened other than through SQLite
    (closing any other descriptor of it would drop the POSIX locks this process' SQLite
    connections hold on it).
    """
    copy = recovered_copy(path) if read_only_uri(path) is None else None
    connection = connect_read_only(copy or path)
    try:
        yield connection
    finally:
        connection.close()
        if copy is not None:
            shutil.rmtree(copy.parent, ignore_errors=True)


def _uri_path(path: Path) -> str:
    from urllib.parse import quote

    return quote(str(path.resolve()))


def _tables(connection: sqlite3.Connection) -> set[str]:
    rows = connection.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'")
    return {name for (name,) in rows}


def _objects(connection: sqlite3.Connection) -> int:
    """Number of schema objects (the first read: it fails on a file that is not SQLite)."""
    return connection.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]


def stored_version(connection: sqlite3.Connection) -> int | None:
    """``meta.schema_version`` as an int, or ``None`` where there is none (not a taskexp database)."""
    if "meta" not in _tables(connection):
        return None
    columns = {row[1] for row in connection.execute("PRAGMA table_info(meta)")}
    if not {"key", "value"} <= columns:
        return None
    row = connection.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
    if row is None:
        return None
    return int(row[0]) if str(row[0]).isdigit() else -1


def quick_check(connection: sqlite3.Connection, path: Path) -> None:
    """Raise :class:`DamagedDatabaseError` unless ``PRAGMA quick_check`` says ``ok``."""
    try:
        problems = [row[0] for row in connection.execute("PRAGMA quick_check(3)")]
    except sqlite3.DatabaseError as exc:
        problems = [str(exc)]
    if problems != ["ok"]:
        first = " ".join(problems[0].replace("*** in database main ***", "").split())  # one line
        raise DamagedDatabaseError(f"database {path} is damaged (PRAGMA quick_check: {first}); "
                                   "restore it from a backup")


def inspect_file(path: Path, check: bool = True) -> Inspection:
    """Classify the file at ``path`` without changing it (see the module docstring).

    :param check: also run ``PRAGMA quick_check`` on a taskexp database.
    :raises DatabaseRefusedError: not an SQLite file, or one that holds another application's tables.
    :raises DamagedDatabaseError: unreadable, or fails the quick check.
    """
    if not path.exists():
        return Inspection("missing")
    wal_file = side_file(path, "-wal")
    wal = wal_file.exists()
    if path.stat().st_size == 0 and not (wal and wal_file.stat().st_size > 0):
        return Inspection("empty")  # (a 0-byte file with a -wal file is a new WAL database before its checkpoint)
    try:
        with read_connection(path) as connection:
            try:
                objects = _objects(connection)
            except sqlite3.DatabaseError as exc:
                if "not a database" in str(exc):
                    raise DatabaseRefusedError(f"{path} is not an SQLite database; choose another --db") from None
                raise
            application_id = connection.execute("PRAGMA application_id").fetchone()[0]
            if objects == 0:
                _refuse_foreign_empty(connection, path, application_id)
                return Inspection("empty", wal=wal)
            version = stored_version(connection)
            tables = _tables(connection)
            if not _is_ours(connection, version, application_id, tables):
                listed = ", ".join(sorted(tables)) or "no tables"
                raise DatabaseRefusedError(f"{path} is not a taskexp database (it holds: {listed}); "
                                           "it was left unchanged; choose another --db")
            if version is not None and version < 0:
                raise DatabaseRefusedError(f"database {path} has an unreadable schema version")
            if check and (version or 0) <= SCHEMA_VERSION:
                quick_check(connection, path)
            return Inspection("taskexp", version, wal)
    except sqlite3.DatabaseError as exc:
        raise DamagedDatabaseError(f"database {path} is damaged ({exc}); restore it from a backup") from None


def _refuse_foreign_empty(connection: sqlite3.Connection, path: Path, application_id: int) -> None:
    """An SQLite file without tables is adopted only if no other application marked it as its own
    (``PRAGMA application_id`` or ``user_version`` set)."""
    user_version = connection.execute("PRAGMA user_version").fetchone()[0]
    if application_id not in (0, APPLICATION_ID) or user_version != 0:
        raise DatabaseRefusedError(f"{path} belongs to another application (PRAGMA application_id "
                                   f"{application_id:#x}, user_version {user_version}); it was left unchanged; "
                                   "choose another --db")


def _is_ours(connection: sqlite3.Connection, version: int | None, application_id: int, tables: set[str]) -> bool:
    """A taskexp database: ``meta.schema_version`` and taskexp's ``application_id`` (schema 2), or no
    ``application_id`` beside ``jobs`` and ``results`` tables with schema 1's columns (which the migration reads)."""
    if version is None or not (application_id == APPLICATION_ID or (application_id == 0 and tables >= V1_TABLES)):
        return False
    return version != 1 or _has_v1_columns(connection, tables)


def _has_v1_columns(connection: sqlite3.Connection, tables: set[str]) -> bool:
    """Whether the ``jobs`` and ``results`` tables have the columns of taskexp's schema 1."""
    if not tables >= V1_TABLES:
        return False

    def columns(table: str) -> set[str]:
        return {row[1] for row in connection.execute(f"PRAGMA table_info({table})")}

    return columns("jobs") >= V1_JOB_COLUMNS and columns("results") >= V1_RESULT_COLUMNS


# --- migrations ------------------------------------------------------------------------------

_V2_TABLES = (
    """CREATE TABLE jobs_v2 (
        id INTEGER NOT NULL,
        kind VARCHAR(32) NOT NULL,
        "key" VARCHAR(64) NOT NULL,
        attempt INTEGER NOT NULL,
        env VARCHAR(64),
        method VARCHAR(32),
        config JSON NOT NULL,
        status VARCHAR(16) NOT NULL,
        seed INTEGER,
        created_at DATETIME NOT NULL,
        started_at DATETIME,
        finished_at DATETIME,
        owner_host VARCHAR(255),
        owner_pid INTEGER,
        owner_started VARCHAR(32),
        heartbeat_at DATETIME,
        versions JSON NOT NULL,
        git_commit VARCHAR(64),
        error TEXT,
        PRIMARY KEY (id),
        CONSTRAINT uq_jobs_key_attempt UNIQUE ("key", attempt)
    )""",
    """CREATE TABLE results_v2 (
        id INTEGER NOT NULL,
        job_id INTEGER NOT NULL,
        kind VARCHAR(32) NOT NULL,
        data JSON NOT NULL,
        PRIMARY KEY (id),
        FOREIGN KEY(job_id) REFERENCES jobs (id)
    )""",
)
_V2_INDEXES = (
    "CREATE INDEX ix_jobs_status ON jobs (status)",
    "CREATE INDEX ix_jobs_kind_status ON jobs (kind, status)",
    "CREATE INDEX ix_jobs_kind_env_method ON jobs (kind, env, method)",
    "CREATE INDEX ix_results_job_id ON results (job_id)",
    "CREATE INDEX ix_results_kind ON results (kind)",
)
_JOB_COLUMNS = ("id", "kind", "key", "attempt", "env", "method", "config", "status", "seed", "created_at",
                "started_at", "finished_at", "owner_host", "owner_pid", "owner_started", "heartbeat_at", "versions",
                "git_commit", "error")


def _finish_batches(kind: str, results: list[tuple[int, str, str]]) -> list[list[tuple[int, str, str]]]:
    """Split a schema-1 job's result rows into the batches of separate ``finish_job`` calls.

    Schema-1 code could finish one job twice (two sweeps on one database, defect D1), appending
    a second set of rows. A training run's rows end with its ``summary`` row and an entropy
    job has one ``entropy`` row, so each such row closes a batch; other kinds are one batch.
    """
    closer = {"train": "summary", "entropy": "entropy"}.get(kind)
    if closer is None:
        return [results] if results else []
    batches: list[list[tuple[int, str, str]]] = [[]]
    for row in results:
        batches[-1].append(row)
        if row[1] == closer:
            batches.append([])
    if not batches[-1]:
        batches.pop()
    if len(batches) > 1 and not any(row[1] == closer for row in batches[-1]):
        batches[-2].extend(batches.pop())  # trailing rows without a closer belong to the last finish
    return batches


def _convert_rows(rows: list[tuple[int, str, str]]) -> list[tuple[int, str, str]]:
    """Merge per-point ``curve`` rows into one row of arrays (it keeps the first point's id)."""
    curve = [(row_id, json.loads(data)) for row_id, kind, data in rows if kind == "curve"]
    if not curve:
        return rows
    merged = json.dumps(curve_row([point for _, point in curve]))
    out = []
    for row_id, kind, data in rows:
        if kind != "curve":
            out.append((row_id, kind, data))
        elif row_id == curve[0][0]:
            out.append((row_id, kind, merged))
    return out


def _v1_to_v2(connection: sqlite3.Connection) -> None:
    """Schema 1 → 2 (see :mod:`taskexp.storage.models`).

    * ``env``/``method`` columns from the configuration, ``attempt`` = 0, 1, ... per key in id
      order (every stored job is kept, so a ``--force`` re-run stays beside the old one);
    * a job finished twice by schema-1 code (its rows form several batches, see
      :func:`_finish_batches`) keeps its first batch; each later batch becomes a job of the
      next attempt, so readers take the newest run instead of pooling both;
    * per-point ``curve`` rows become one row of arrays;
    * ``running`` rows get no owner, so the next writer reclaims them.
    """
    for statement in _V2_TABLES:
        connection.execute(statement)
    results: dict[int, list[tuple[int, str, str]]] = {}
    for row_id, job_id, kind, data in connection.execute("SELECT id, job_id, kind, data FROM results ORDER BY id"):
        results.setdefault(job_id, []).append((row_id, kind, data))
    jobs = connection.execute("SELECT id, kind, key, config, status, seed, created_at, started_at, finished_at, "
                              "versions, git_commit, error FROM jobs ORDER BY id").fetchall()
    attempts: dict[str, int] = {}
    next_id = max((job[0] for job in jobs), default=0) + 1
    later: list[tuple[tuple, list[tuple[int, str, str]]]] = []
    for job in jobs:
        job_id, kind, key, config_text, status, seed, created, started, finished, versions, commit, error = job
        config = json.loads(config_text)
        env, method = config.get("env"), config.get("method")
        attempt = attempts[key] = attempts.get(key, -1) + 1
        batches = _finish_batches(kind, results.get(job_id, [])) or [[]]
        row = (job_id, kind, key, attempt, env, method, config_text, status, seed, created, started, finished,
               None, None, None, None, versions or "{}", commit, error)
        connection.execute(f"INSERT INTO jobs_v2 ({', '.join(_JOB_COLUMNS)}) VALUES ({', '.join('?' * 19)})", row)
        _insert_results(connection, job_id, batches[0])
        later += [(row, batch) for batch in batches[1:]]
    for row, batch in later:  # the later finishes of twice-finished jobs, as newer attempts
        key = row[2]
        attempt = attempts[key] = attempts[key] + 1
        connection.execute(f"INSERT INTO jobs_v2 ({', '.join(_JOB_COLUMNS)}) VALUES ({', '.join('?' * 19)})",
                           (next_id, *row[1:3], attempt, *row[4:]))
        _insert_results(connection, next_id, batch)
        next_id += 1
    connection.execute("DROP TABLE results")
    connection.execute("DROP TABLE jobs")
    connection.execute("ALTER TABLE jobs_v2 RENAME TO jobs")
    connection.execute("ALTER TABLE results_v2 RENAME TO results")
    for statement in _V2_INDEXES:
        connection.execute(statement)
    connection.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
    connection.execute(f"PRAGMA application_id = {APPLICATION_ID}")


def _insert_results(connection: sqlite3.Connection, job_id: int, rows: list[tuple[int, str, str]]) -> None:
    connection.executemany("INSERT INTO results_v2 (id, job_id, kind, data) VALUES (?, ?, ?, ?)",
                           [(row_id, job_id, kind, data) for row_id, kind, data in _convert_rows(rows)])


MIGRATIONS: dict[int, Callable[[sqlite3.Connection], None]] = {1: _v1_to_v2}


def _migrate(connection: sqlite3.Connection, version: int) -> None:
    for step in range(version, SCHEMA_VERSION):
        MIGRATIONS[step](connection)


def backup_path(path: Path, version: int) -> Path:
    """``<stem>.schema<version>-backup<suffix>`` beside ``path`` (numbered if that exists)."""
    candidate = path.with_name(f"{path.stem}.schema{version}-backup{path.suffix}")
    number = 2
    while candidate.exists():
        candidate = path.with_name(f"{path.stem}.schema{version}-backup-{number}{path.suffix}")
        number += 1
    return candidate


def upgrade_in_place(path: Path, lock_timeout: float) -> Path | None:
    """Migrate the taskexp database at ``path`` to :data:`SCHEMA_VERSION`, in place.

    Holding the write lock (waiting up to ``lock_timeout`` s for it) the version is read
    again (another process may have migrated meanwhile), the file is quick-checked and copied
    to :func:`backup_path` (SQLite's backup API), and all migrations run in one transaction;
    then the file is vacuumed and switched to WAL. On any error the transaction is rolled back and the backup removed.

    :return: the backup's path, or ``None`` if there was nothing to do.
    """
    with closing(sqlite3.connect(path, isolation_level=None, timeout=lock_timeout)) as connection:
        connection.execute("PRAGMA foreign_keys=OFF")
        connection.execute("BEGIN IMMEDIATE")  # no other writer from here on; readers may go on until COMMIT
        backup = None
        try:
            version = stored_version(connection)
            if version is None or version >= SCHEMA_VERSION:
                connection.execute("ROLLBACK")
                return None
            quick_check(connection, path)
            backup = backup_path(path, version)
            with read_connection(path) as source, closing(sqlite3.connect(backup)) as copy:
                source.backup(copy)  # SQLite's online backup: the state this transaction starts from
            _migrate(connection, version)
            connection.execute("COMMIT")
        except BaseException:
            if connection.in_transaction:
                connection.execute("ROLLBACK")
            if backup is not None:
                backup.unlink(missing_ok=True)
            raise
        connection.execute("VACUUM")  # the rebuilt tables leave the old pages free
        connection.execute("PRAGMA journal_mode=WAL")
    return backup


def migrated_copy(path: Path, version: int) -> Path:
    """A temporary, migrated copy of the database at ``path`` (which is only read). The caller removes it."""
    folder = Path(tempfile.mkdtemp(prefix="taskexp-migrated-"))
    target = folder / path.name
    try:
        with read_connection(path) as source, closing(sqlite3.connect(target, isolation_level=None)) as copy:
            source.backup(copy)
            copy.execute("PRAGMA foreign_keys=OFF")
            copy.execute("BEGIN EXCLUSIVE")
            _migrate(copy, version)
            copy.execute("COMMIT")
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return target
