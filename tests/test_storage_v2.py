"""Schema v2 of the results database: the schema-1 migration, whose files are used, integrity, job keys.

The schema-1 fixture ``tests/data/schema1.sqlite`` was written by the schema-1 code
(``tests/data/make_schema1_fixture.py``); its reports by that code are the golden files in
``tests/data/schema1_reports/`` (``tests/data/regen_schema1_goldens.py`` regenerates them
after a deliberate change of a report's format).
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sqlite3
from pathlib import Path

import pytest
from sqlalchemy.exc import IntegrityError

from taskexp.errors import TaskexpError
from taskexp.storage import (
    SCHEMA_VERSION,
    Claim,
    DamagedDatabaseError,
    Database,
    DatabaseRefusedError,
    JobStateError,
)
from taskexp.storage.migrations import curve_points, curve_row
from taskexp.storage.models import APPLICATION_ID

DATA = Path(__file__).resolve().parent / "data"
FIXTURE = DATA / "schema1.sqlite"
_spec = importlib.util.spec_from_file_location("schema1_goldens", DATA / "regen_schema1_goldens.py")
assert _spec is not None and _spec.loader is not None
goldens = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(goldens)

SMALL = ("--configs", "8", "--samples", "10")


def assert_one_line_error(code, out, err, contains: str | None = None):
    assert code == 2, (code, out, err)
    assert err.startswith("error: ") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err + out
    if contains is not None:
        assert contains in err, repr(err)


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def v1_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "db"
    folder.mkdir()
    shutil.copyfile(FIXTURE, folder / "results.sqlite")
    return folder / "results.sqlite"


def dump(path: Path) -> list[str]:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as connection:
        return list(connection.iterdump())


def v1_rows(path: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as connection:
        return connection.execute(sql).fetchall()


# --- the schema-1 fixture -----------------------------------------------------------------------


def test_read_only_commands_read_schema_1_as_is_and_print_the_golden_reports(tmp_path, cli):
    path = v1_copy(tmp_path)
    before = snapshot(path.parent)
    for name, argv in goldens.REPORTS.items():
        assert goldens.render_report(path, argv) == (goldens.GOLDEN / name).read_text(), name
    assert cli("jobs", "--db", path)[0] == 0
    assert snapshot(path.parent) == before  # not migrated, no backup, no -wal/-shm: nothing written


def test_schema_1_is_migrated_in_place_with_a_backup_and_identical_reports(tmp_path):
    path = v1_copy(tmp_path)
    original = dump(path)
    old_jobs = v1_rows(path, "SELECT id, kind, key, status, config FROM jobs ORDER BY id")
    old_curves = v1_rows(path, "SELECT job_id, data FROM results WHERE kind = 'curve' ORDER BY id")
    db = Database(str(path))
    assert db.backup == path.with_name("results.schema1-backup.sqlite")
    assert dump(db.backup) == original  # the backup is the schema-1 database
    with sqlite3.connect(path) as connection:
        assert connection.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        assert connection.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert connection.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ("2",)
    for name, argv in goldens.REPORTS.items():
        assert goldens.render_report(path, argv) == (goldens.GOLDEN / name).read_text(), name
    jobs = db.jobs()
    assert [(j.id, j.kind, j.key, j.status, j.config) for j in jobs] == [
        (i, kind, key, status, json.loads(config)) for i, kind, key, status, config in old_jobs]
    assert all(j.env == j.config["env"] and j.method == j.config["method"] for j in jobs)
    attempts = {}
    for job in jobs:
        attempts.setdefault(job.key, []).append(job.attempt)
    assert sorted(attempts.values()) == sorted([[0]] * (len(attempts) - 2) + [[0, 1], [0, 1]])  # two --force re-runs
    # A learning curve is one row of arrays now.
    curves = db.latest_results("train", "curve")
    assert len(curves) == 6 and all(isinstance(result.data["step"], list) for _, result in curves)
    points = {job.id: curve_points(result.data) for job, result in curves}
    for job_id in {job_id for job_id, _ in old_curves}:
        old = [{k: v for k, v in json.loads(data).items() if k != "mode"} for j, data in old_curves if j == job_id]
        assert points[job_id] == old
    assert len(points[6]) == 3  # the run with curve_every=1: points at 0, 3000, 6000 steps
    # The schema-1 `running` row has no owner: the next writer reclaims it.
    [stale] = [job for job in jobs if job.status == "running"]
    assert db.is_stale(stale) and db.claim_job(stale.id) is Claim.CLAIMED
    assert Database(str(path)).backup is None  # migrated once
    assert sorted(p.name for p in path.parent.glob("*backup*")) == ["results.schema1-backup.sqlite"]


def test_migrated_schema_is_the_schema_of_a_new_database(tmp_path):
    migrated, new = v1_copy(tmp_path), tmp_path / "new.sqlite"
    Database(str(migrated)).close()
    Database(str(new)).close()

    def schema(path: Path) -> dict:
        with sqlite3.connect(path) as connection:
            tables = [name for (name,) in connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
            return {table: (connection.execute(f"PRAGMA table_info({table})").fetchall(),
                            sorted(row[1:] for row in connection.execute(f"PRAGMA index_list({table})")),
                            connection.execute(f"PRAGMA foreign_key_list({table})").fetchall(),
                            {index: connection.execute(f"PRAGMA index_info({index})").fetchall()
                             for _, index, *_ in connection.execute(f"PRAGMA index_list({table})")})
                    for table in sorted(tables)}

    assert schema(migrated) == schema(new)


def test_a_job_finished_twice_by_schema_1_code_becomes_two_attempts(tmp_path):
    """Schema-1 databases hit by D1 hold jobs with two sets of rows; readers must not pool them."""
    path = v1_copy(tmp_path)
    with sqlite3.connect(path) as connection:  # the second sweep's finish_job of job 1, appended
        for kind, data in connection.execute("SELECT kind, data FROM results WHERE job_id = 1 ORDER BY id").fetchall():
            row = json.loads(data)
            if kind == "eval":
                row["performance"] += 1000.0
            connection.execute("INSERT INTO results (job_id, kind, data) VALUES (1, ?, ?)", (kind, json.dumps(row)))
    db = Database(str(path))
    [first, second] = [job for job in db.jobs() if job.key == db.jobs()[0].key]
    assert (first.id, first.attempt, second.attempt) == (1, 0, 1) and second.status == "done"
    evals = [(job.id, result.data) for job, result in db.latest_results("train", "eval") if job.key == first.key]
    assert [(job_id, data["mode"]) for job_id, data in evals] == [(second.id, "stochastic"),
                                                                  (second.id, "deterministic")]
    assert all(data["performance"] >= 1000 for _, data in evals)
    assert [r.kind for r in db.find_done(first.key).results] == ["eval", "eval", "curve", "summary"]


# --- whose files are used ----------------------------------------------------------------------


def _foreign(path: Path, kind: str) -> None:
    if kind == "text":
        path.write_text("name,value\nnot,a database\n")
        return
    statements = {
        "other-table": ["CREATE TABLE foo (x INT)"],
        "other-jobs-table": ["CREATE TABLE jobs (id INTEGER PRIMARY KEY, owner TEXT)",
                             "INSERT INTO jobs VALUES (1, 'me')"],
        "meta-without-version": ["CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)", "CREATE TABLE jobs (id INT)",
                                 "CREATE TABLE results (id INT)", "INSERT INTO meta VALUES ('owner', 'someone')"],
        "other-application": ["PRAGMA application_id = 42", "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)",
                              "INSERT INTO meta VALUES ('schema_version', '2')"],
    }[kind]
    with sqlite3.connect(path) as connection:
        for statement in statements:
            connection.execute(statement)
    connection.close()


COMMANDS = {
    "jobs": ["jobs"],
    "jobs --failed": ["jobs", "--failed"],
    "report": ["report"],
    "report success": ["report", "--table", "success", "--env", "planar-reach"],
    "sweep --dry-run": ["sweep", "--nsr", "0", "--std", "1", "--seeds", "1", "--steps", "1000", "--dry-run"],
    "sweep": ["sweep", "--nsr", "0", "--std", "1", "--seeds", "1", "--steps", "1000", "--workers", "0"],
    "entropy": ["entropy", "--power", "0", *SMALL],
    "train": ["train", "--steps", "1000"],
    "plot entropy": ["plot", "entropy", "--out", "{folder}/e.png"],
    "plot curves": ["plot", "curves", "--out", "{folder}/c.png"],
}


@pytest.mark.parametrize("kind", ["other-table", "other-jobs-table", "meta-without-version", "other-application",
                                  "text"])
def test_a_foreign_file_is_refused_by_every_command_and_left_untouched(cli, tmp_path, kind):
    folder = tmp_path / "theirs"
    folder.mkdir()
    path = folder / "f.sqlite"
    _foreign(path, kind)
    before = snapshot(folder)
    for name, argv in COMMANDS.items():
        code, out, err = cli(*[a.format(folder=folder) for a in argv], "--db", path)
        assert_one_line_error(code, out, err, str(path))
        assert "not a taskexp database" in err or "not an SQLite database" in err, (name, err)
        assert snapshot(folder) == before, name  # byte-identical, and no -journal/-wal/-shm/png left


def test_read_only_commands_create_nothing(cli, tmp_path):
    missing = tmp_path / "no-folder" / "x.sqlite"
    for name in ("jobs", "report", "report success", "plot entropy"):
        argv = [a.format(folder=tmp_path) for a in COMMANDS[name]]
        assert_one_line_error(*cli(*argv, "--db", missing), "no database")
    code, out, _ = cli(*COMMANDS["sweep --dry-run"], "--db", missing)
    assert code == 0 and out.startswith("1 jobs to run (0 of 1 stored)")
    assert not missing.parent.exists()


def test_read_only_commands_leave_a_taskexp_database_unchanged(cli, tmp_path):
    path = tmp_path / "db" / "ours.sqlite"
    assert cli("entropy", "--power", "0", *SMALL, "--db", path)[0] == 0
    before = snapshot(path.parent)
    assert list(before) == ["ours.sqlite"]  # WAL files are gone when the last connection closes
    for name in ("jobs", "jobs --failed", "report", "sweep --dry-run", "plot entropy"):
        code, _, err = cli(*[a.format(folder=tmp_path) for a in COMMANDS[name]], "--db", path)
        assert code == 0, (name, err)
        assert snapshot(path.parent) == before, name


def test_an_empty_file_becomes_a_database_only_when_written(cli, tmp_path):
    path = tmp_path / "empty.sqlite"
    path.touch()
    assert_one_line_error(*cli("report", "--db", path), "empty")
    assert_one_line_error(*cli("jobs", "--db", path), "empty")
    assert path.read_bytes() == b""
    assert cli("entropy", "--power", "0", *SMALL, "--db", path)[0] == 0
    assert len(Database(str(path)).jobs()) == 2


def test_a_newer_schema_is_refused_and_left_unchanged(tmp_path):
    path = tmp_path / "future.sqlite"
    Database(str(path)).close()
    with sqlite3.connect(path) as connection:
        connection.execute("UPDATE meta SET value = '3' WHERE key = 'schema_version'")
    connection.close()
    before = snapshot(tmp_path)
    for create in (True, False):
        with pytest.raises(DatabaseRefusedError, match="schema version 3, newer"):
            Database(str(path), create=create)
    assert snapshot(tmp_path) == before


# --- damaged files ------------------------------------------------------------------------------


def _damaged(cli, tmp_path: Path, how: str) -> Path:
    path = tmp_path / "db" / "damaged.sqlite"
    assert cli("entropy", "--power", "-1..1", *SMALL, "--db", path)[0] == 0
    data = bytearray(path.read_bytes())
    if how == "overwritten":  # the case: 800 bytes at offset 12388 (page 4: the jobs table)
        data[12388:12388 + 800] = bytes((37 * i + 11) % 256 for i in range(800))
    else:
        data = data[:len(data) // 2]
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("how", ["overwritten", "truncated"])
def test_a_damaged_database_is_refused_by_readers_and_writers(cli, tmp_path, how):
    path = _damaged(cli, tmp_path, how)
    before = snapshot(path.parent)
    for argv in (["report"], ["report", "--format", "csv"], ["jobs"], ["entropy", "--power", "0", *SMALL],
                 ["sweep", "--nsr", "0", "--std", "1", "--seeds", "1", "--steps", "1000", "--dry-run"]):
        code, out, err = cli(*argv, "--db", path)
        assert_one_line_error(code, out, err, f"database {path} is damaged")
        assert out == ""  # not a single row printed
    assert snapshot(path.parent) == before
    with pytest.raises(DamagedDatabaseError):
        Database(str(path))


# --- jobs, keys, results ------------------------------------------------------------------------


def test_a_plain_key_has_one_job_and_force_adds_attempts(tmp_path):
    db = Database(str(tmp_path / "keys.sqlite"))
    configs = [{"kind": "test", "env": "e", "method": "m", "x": x} for x in range(3)]
    first = db.ensure_jobs(configs)
    again = db.ensure_jobs(configs + configs)
    assert {key: job.id for key, job in again.items()} == {key: job.id for key, job in first.items()}
    assert len(db.jobs()) == 3
    row = {c.name: getattr(db.jobs()[0], c.name) for c in db.jobs()[0].__table__.columns if c.name != "id"}
    with pytest.raises(IntegrityError), db._writer.begin() as session:  # the database itself refuses a duplicate
        session.execute(db.jobs()[0].__table__.insert(), [row])
    for job in first.values():
        db.mark_running(job.id)
        db.finish_job(job.id, [("value", {"x": job.config["x"], "attempt": 0})])
    forced = db.start_job(configs[1], force=True)
    db.finish_job(forced, [("value", {"x": 1, "attempt": 1})])
    assert [(j.config["x"], j.attempt) for j in db.jobs()] == [(0, 0), (1, 0), (2, 0), (1, 1)]
    latest = db.latest_results("test", "value")
    assert sorted((r.data["x"], r.data["attempt"]) for _, r in latest) == [(0, 0), (1, 1), (2, 0)]
    assert [r.data["x"] for _, r in db.latest_results("test", env="e", method="m")] == [0, 2, 1]
    assert db.latest_results("test", env="other") == []
    with pytest.raises(TaskexpError, match="cannot filter jobs by steps"):
        db.latest_results("test", steps=3)


def test_finishing_a_finished_job_is_refused_and_appends_nothing(tmp_path):
    db = Database(str(tmp_path / "twice.sqlite"))
    job_id = db.add_job({"kind": "test", "x": 1})
    db.mark_running(job_id)
    db.finish_job(job_id, [("value", {"x": 1})])
    with pytest.raises(JobStateError, match=f"job {job_id} is already done"):
        db.finish_job(job_id, [("value", {"x": 2})])
    with pytest.raises(JobStateError):
        db.fail_job(job_id, "late failure")
    assert db.claim_job(job_id) is Claim.DONE
    [job] = db.jobs()
    assert job.status == "done" and [r.data for r in db.find_done(job.key).results] == [{"x": 1}]


def test_curve_points_are_stored_as_one_row_of_arrays(tmp_path):
    points = [{"step": s, "mode": "stochastic", "episodes": 10, "mean_return": 2.0 * s, "performance": s / 2,
               "success": s > 5, "rms_action_norm": 1.0} for s in (0, 3, 6, 9)]
    row = curve_row(points)
    assert row == {"step": [0, 3, 6, 9], "episodes": 10, "mean_return": [0.0, 6.0, 12.0, 18.0],
                   "performance": [0.0, 1.5, 3.0, 4.5], "success": [False, False, True, True],
                   "rms_action_norm": [1.0] * 4}
    assert curve_points(row) == [{k: v for k, v in p.items() if k != "mode"} for p in points]
    db = Database(str(tmp_path / "curve.sqlite"))
    job_id = db.add_job({"kind": "train", "env": "planar-reach", "x": 1})
    db.finish_job(job_id, [("eval", {"mode": "stochastic"}), *[("curve", p) for p in points], ("summary", {})])
    results = db.find_done(db.jobs()[0].key).results
    assert [(r.kind, r.data) for r in results] == [("eval", {"mode": "stochastic"}), ("curve", row), ("summary", {})]


def test_lock_timeout_comes_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("TASKEXP_DB_LOCK_TIMEOUT", "7.5")
    assert Database(str(tmp_path / "a.sqlite")).lock_timeout == 7.5
    monkeypatch.setenv("TASKEXP_DB_LOCK_TIMEOUT", "soon")
    with pytest.raises(TaskexpError, match="TASKEXP_DB_LOCK_TIMEOUT"):
        Database(str(tmp_path / "a.sqlite"))


def test_schema_version_constant():
    assert SCHEMA_VERSION == 2


def _set_owner(db: Database, job_id: int, **values) -> None:
    from sqlalchemy import update

    from taskexp.storage import Job

    with db._writer.begin() as session:
        session.execute(update(Job).where(Job.id == job_id).values(status="running", **values))


def test_an_owner_on_another_host_holds_its_job_until_its_lease_expires(tmp_path):
    from datetime import timedelta

    from taskexp.storage.database import now
    from taskexp.storage.lease import LEASE_SECONDS

    db = Database(str(tmp_path / "lease.sqlite"))
    job_id = db.add_job({"kind": "test", "x": 1})
    _set_owner(db, job_id, owner_host="another-host", owner_pid=1, heartbeat_at=now())
    assert db.claim_job(job_id) is Claim.HELD and not db.is_stale(db.jobs()[0])
    _set_owner(db, job_id, heartbeat_at=now() - timedelta(seconds=LEASE_SECONDS + 1))
    assert db.is_stale(db.jobs()[0]) and db.claim_job(job_id) is Claim.CLAIMED
    [job] = db.jobs()
    assert (job.owner_host, job.owner_pid) == (db._owner.host, db._owner.pid)


def test_the_heartbeat_refreshes_the_lease_while_a_job_runs(tmp_path):
    import time

    from taskexp.jobs.cached import run_cached

    db = Database(str(tmp_path / "beat.sqlite"))
    seen = []

    def compute():
        time.sleep(0.6)
        seen.append(db.jobs()[0].heartbeat_at)  # read from the main thread while the heartbeat thread writes
        return [("value", {"x": 1})]

    run_cached(db, {"kind": "test", "x": 1}, compute, heartbeat_seconds=0.1)
    [job] = db.jobs()
    assert seen[0] > job.started_at  # refreshed by the heartbeat thread during the run
    assert db.heartbeat([job.id]) == 0  # done: no lease to refresh
