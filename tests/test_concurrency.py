"""Several processes on one results database: each job runs once, counts stay right, locks are waited out.

These start real processes (``tests/sweep_driver.py``, ``python -m taskexp.cli.main``).
"""

from __future__ import annotations

import sqlite3
import time
from collections import Counter
from pathlib import Path

import pytest

from proc_helpers import driver, taskexp
from taskexp.jobs.executor import InlineExecutor
from taskexp.jobs.sweep import plan_sweep, run_sweep
from taskexp.storage import Database, UnstoredResultsError


def logged_jobs(values, log: Path, sleep: float = 0.0) -> list[dict]:
    return [{"kind": "call", "target": "jobs_helpers:logged", "x": x, "log": str(log), "sleep": sleep, "steps": 1}
            for x in values]


def executions(log: Path) -> Counter:
    return Counter(int(line.split()[0]) for line in log.read_text().splitlines())


def result_rows(db_path: Path) -> Counter:
    with sqlite3.connect(db_path) as connection:
        rows = connection.execute("SELECT j.config, count(r.id) FROM jobs j LEFT JOIN results r ON r.job_id = j.id "
                                  "GROUP BY j.id").fetchall()
    import json

    return Counter({json.loads(config)["x"]: count for config, count in rows})


def test_two_sweeps_with_overlapping_grids_run_each_job_once(tmp_path):
    db, log = tmp_path / "shared.sqlite", tmp_path / "executions.log"
    Database(str(db)).close()  # both drivers find the database (creating it is raced in another test)
    first = driver(db, logged_jobs(range(0, 8), log, sleep=0.15))
    second = driver(db, logged_jobs(range(4, 12), log, sleep=0.15))
    outputs = [process.communicate(timeout=120) for process in (first, second)]
    assert [first.returncode, second.returncode] == [0, 0], outputs
    # Every sweep ends with the whole state of its grid, whoever ran the jobs.
    for out, _ in outputs:
        assert "done=8 failed=0" in out and "total=8" in out, outputs
    ran = executions(log)
    assert sorted(ran) == list(range(12)) and set(ran.values()) == {1}, ran  # each job once between them
    assert result_rows(db) == Counter({x: 1 for x in range(12)})  # one job row per key, one result row each
    elsewhere = [int(out.split("elsewhere=")[1].split()[0]) for out, _ in outputs]
    assert sum(elsewhere) <= 4  # only the overlap (4..7) can be counted as done by the other sweep


@pytest.mark.slow
def test_two_sweeps_race_for_a_new_database(tmp_path):
    db, log = tmp_path / "new.sqlite", tmp_path / "executions.log"
    processes = [driver(db, logged_jobs(range(5), log)) for _ in range(2)]
    outputs = [process.communicate(timeout=120) for process in processes]
    assert [p.returncode for p in processes] == [0, 0], outputs
    assert all("done=5 failed=0" in out for out, _ in outputs), outputs
    assert set(executions(log).values()) == {1} and len(executions(log)) == 5
    assert result_rows(db) == Counter({x: 1 for x in range(5)})


@pytest.mark.slow
def test_two_identical_entropy_commands_store_one_row_per_key(tmp_path):
    db = tmp_path / "entropy.sqlite"
    argv = ("entropy", "--power", "-1..2:0.25", "--configs", "40", "--samples", "40", "--db", db)
    processes = [taskexp(*argv) for _ in range(2)]
    outputs = [process.communicate(timeout=180) for process in processes]
    assert [p.returncode for p in processes] == [0, 0], outputs
    with sqlite3.connect(db) as connection:
        jobs, keys = connection.execute("SELECT count(*), count(DISTINCT key) FROM jobs").fetchone()
        rows = connection.execute("SELECT count(*) FROM results").fetchone()[0]
        statuses = {status for (status,) in connection.execute("SELECT status FROM jobs")}
    assert jobs == keys == rows == 14 and statuses == {"done"}  # joint + 13 powers, each measured once
    measured = [int(err.rsplit(" rows: ", 1)[1].split()[0]) for _, err in outputs]
    assert sum(measured) == 14, outputs  # the other command reused what one measured


def test_a_result_finished_while_another_process_holds_the_lock_is_stored(tmp_path):
    """An external write lock held longer than SQLite's busy timeout (2 s) but inside the retry budget."""
    path = tmp_path / "locked.sqlite"
    db = Database(str(path), lock_timeout=30)
    config = {"kind": "call", "target": "jobs_helpers:hold_lock_then_succeed", "x": 1, "db": str(path), "hold": 3.5,
              "ready": str(tmp_path / "ready")}
    started = time.monotonic()
    status = run_sweep(db, plan_sweep(db, [config]), InlineExecutor(), poll_seconds=0.05)
    assert time.monotonic() - started >= 3.0  # it really met the lock
    assert (status.done, status.failed) == (1, 0)
    [job] = db.jobs()
    assert job.status == "done" and [r.data for r in db.find_done(job.key).results] == [{"x": 1}]


def test_a_result_that_cannot_be_stored_is_named_not_dropped(tmp_path):
    path = tmp_path / "locked.sqlite"
    db = Database(str(path), lock_timeout=0.3)
    config = {"kind": "call", "target": "jobs_helpers:hold_lock_then_succeed", "x": 7, "db": str(path), "hold": 2.5,
              "ready": str(tmp_path / "ready")}
    plan = plan_sweep(db, [config])
    with pytest.raises(UnstoredResultsError, match=rf"job {plan.todo[0][0]} \(x 7\).*stayed locked"):
        run_sweep(db, plan, InlineExecutor(), poll_seconds=0.05)
    later = Database(str(path), lock_timeout=10)  # waits for the lock to go
    [job] = later.jobs()
    assert job.status == "running" and result_rows(path) == Counter({7: 0})  # still claimed, nothing half-stored
    assert later.is_stale(job) is False  # this process still owns it; once it exits, the next sweep reclaims it


RUN_CACHED = """
import sys, time
from taskexp.jobs.cached import run_cached
from taskexp.storage import Database
db = Database(sys.argv[1])
log = sys.argv[2]
def compute(x):
    with open(log, "a") as handle:
        handle.write(f"{x} 0\\n")
    time.sleep(0.1)
    return [("value", {"x": x})]
reused = sum(run_cached(db, {"kind": "test", "x": x}, lambda: compute(x))[1] for x in range(10))
print("reused", reused)
"""


def test_two_processes_running_the_same_cached_jobs_compute_each_once(tmp_path):
    """``run_cached`` (``taskexp train`` / ``taskexp entropy``) in two processes at once."""
    import subprocess
    import sys

    from proc_helpers import environment

    db, log = tmp_path / "cached.sqlite", tmp_path / "executions.log"
    Database(str(db)).close()
    processes = [subprocess.Popen([sys.executable, "-c", RUN_CACHED, str(db), str(log)], env=environment(),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [process.communicate(timeout=120) for process in processes]
    assert [p.returncode for p in processes] == [0, 0], outputs
    assert executions(log) == Counter({x: 1 for x in range(10)})
    assert result_rows(db) == Counter({x: 1 for x in range(10)})
    assert sum(int(out.split()[1]) for out, _ in outputs) == 10  # what one computed, the other reused


@pytest.mark.slow
def test_two_taskexp_sweeps_on_one_database(tmp_path):
    """The issue's reproduction (D1/D2), smaller: the second sweep starts while the first runs."""
    db = tmp_path / "x.sqlite"
    grid = ("sweep", "--env", "planar-reach", "--nsr", "0,50", "--std", "1.0", "--seeds", "2", "--steps", "3000",
            "--workers", "1", "--db", db)
    first = taskexp(*grid)
    time.sleep(6)
    second = taskexp(*grid)
    outputs = [process.communicate(timeout=600) for process in (first, second)]
    assert [first.returncode, second.returncode] == [0, 0], outputs
    assert all(out.startswith("sweep finished: 4 of 4 done, 0 failed") or out.startswith("0 jobs to run")
               for out, _ in outputs), outputs
    with sqlite3.connect(db) as connection:
        counts = connection.execute("SELECT j.id, sum(r.kind = 'eval'), sum(r.kind = 'curve'), sum(r.kind = 'summary') "
                                    "FROM jobs j JOIN results r ON r.job_id = j.id GROUP BY j.id").fetchall()
        assert connection.execute("SELECT count(*), count(DISTINCT key) FROM jobs").fetchone() == (4, 4)
    assert [row[1:] for row in counts] == [(2, 1, 1)] * 4, counts
