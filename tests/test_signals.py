"""Crashes and signals leave nothing behind: no orphaned workers, no job ``running`` forever.

A sweep runs in its own process (``tests/sweep_driver.py``, the run loop and SIGTERM handling
of ``taskexp sweep``) on one worker whose job blocks until the test releases it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from proc_helpers import alive, children, driver, environment, taskexp, wait_until
from taskexp.jobs.cached import run_cached
from taskexp.storage import Claim, Database, MissingDatabaseError

GONE_WITHIN = 5.0  # seconds for every worker to exit after its coordinator is gone


def running_jobs(db: Path) -> int:
    """``running`` jobs in ``db`` (0 while the database is still being created)."""
    try:
        return sum(job.status == "running" for job in Database(str(db), create=False).jobs())
    except MissingDatabaseError:
        return 0


def blocking_job(tmp_path: Path) -> dict:
    return {"kind": "call", "target": "jobs_helpers:block", "x": 0, "marker": str(tmp_path / "started"),
            "release": str(tmp_path / "release"), "steps": 1}


def start_blocked_sweep(tmp_path: Path) -> tuple[subprocess.Popen, int, Path]:
    """A driver with one worker running the blocking job: (driver, worker pid, database)."""
    db = tmp_path / "sweep.sqlite"
    process = driver(db, [blocking_job(tmp_path)], workers=1)
    marker = tmp_path / "started"
    assert wait_until(marker.exists, 60), process.communicate(timeout=5)
    worker = int(marker.read_text())
    assert worker in children(process.pid) and alive(worker)
    return process, worker, db


def test_sigterm_of_a_sweep_stops_its_workers_and_requeues_the_job(tmp_path):
    process, _, db = start_blocked_sweep(tmp_path)
    helpers = children(process.pid)  # the worker and multiprocessing's resource tracker
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=30)
    assert process.returncode == 143, (out, err)
    assert err.count("\n") == 1 and err.startswith("error: terminated"), err  # one line, no traceback
    assert wait_until(lambda: not any(alive(pid) for pid in helpers), GONE_WITHIN), [p for p in helpers if alive(p)]
    [job] = Database(str(db), create=False).jobs()
    assert (job.status, job.error, job.owner_pid) == ("pending", "interrupted", None)
    (tmp_path / "release").touch()  # the next sweep runs it to the end
    rerun = driver(db, [blocking_job(tmp_path)], workers=0)
    assert "done=1 failed=0" in rerun.communicate(timeout=60)[0]
    assert Database(str(db), create=False).jobs()[0].status == "done"


def test_kill_9_of_a_sweep_leaves_no_worker_and_a_reclaimable_job(tmp_path, cli):
    process, _, db = start_blocked_sweep(tmp_path)
    helpers = children(process.pid)
    process.kill()
    process.communicate(timeout=10)
    # The worker notices that its parent is gone (watchdog on getppid) and exits at once.
    assert wait_until(lambda: not any(alive(pid) for pid in helpers), GONE_WITHIN), [p for p in helpers if alive(p)]
    database = Database(str(db), create=False)
    [job] = database.jobs()
    assert job.status == "running" and job.owner_pid == process.pid
    assert database.is_stale(job)  # its owner is gone: `taskexp jobs` shows it as stale
    code, out, _ = cli("jobs", "--db", db)
    assert code == 0
    header = next(line for line in out.splitlines() if "stale" in line)
    row = next(line for line in out.splitlines() if " call " in line)
    columns = [c.strip() for c in header.strip("┃ ").split("┃")]
    assert [c.strip() for c in row.strip("│ ").split("│")][columns.index("stale")] == "1", out
    (tmp_path / "release").touch()
    rerun = driver(db, [blocking_job(tmp_path)], workers=0)  # the next sweep reclaims it and finishes it
    assert "done=1 failed=0" in rerun.communicate(timeout=60)[0]
    [job] = Database(str(db), create=False).jobs()
    assert job.status == "done" and job.owner_pid == rerun.pid


KILLED_RUN = """
import sys, time
from taskexp.jobs.cached import run_cached
from taskexp.storage import Database
def compute():
    open(sys.argv[2], "w").write("computing")
    time.sleep(120)
run_cached(Database(sys.argv[1]), {"kind": "test", "x": 1}, compute)
"""


def test_kill_9_of_a_single_run_does_not_leave_it_running_forever(tmp_path):
    """What ``taskexp train`` / ``taskexp entropy`` do (``run_cached``), killed with -9 mid-computation."""
    db, marker = tmp_path / "run.sqlite", tmp_path / "computing"
    process = subprocess.Popen([sys.executable, "-c", KILLED_RUN, str(db), str(marker)], env=environment())
    assert wait_until(marker.exists, 60)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=10)
    database = Database(str(db))
    [job] = database.jobs()
    assert job.status == "running" and database.is_stale(job)
    rows, reused = run_cached(database, {"kind": "test", "x": 1}, lambda: [("value", {"x": 1})])
    assert (rows, reused) == ([("value", {"x": 1})], False)  # reclaimed and computed here
    assert [(j.id, j.status) for j in database.jobs()] == [(job.id, "done")]


def test_a_live_owner_is_not_reclaimed_and_a_reused_pid_is(tmp_path):
    database = Database(str(tmp_path / "lease.sqlite"))
    job_id = database.add_job({"kind": "test", "x": 1})
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        with database._writer.begin() as session:  # another live process on this host owns it
            from sqlalchemy import update

            from taskexp.storage import Job
            from taskexp.storage.database import now
            session.execute(update(Job).where(Job.id == job_id).values(
                status="running", owner_host=database._owner.host, owner_pid=sleeper.pid, owner_started="1",
                heartbeat_at=now()))
        # owner_started "1" is not the sleeper's start time: the pid was reused, the owner is gone
        assert database.claim_job(job_id) is Claim.CLAIMED
        from taskexp.storage.lease import process_start_token
        with database._writer.begin() as session:
            session.execute(update(Job).where(Job.id == job_id).values(
                owner_pid=sleeper.pid, owner_started=process_start_token(sleeper.pid)))
        assert database.claim_job(job_id) is Claim.HELD
    finally:
        sleeper.kill()
        sleeper.wait()
    assert database.claim_job(job_id) is Claim.CLAIMED  # its owner died


@pytest.mark.slow
def test_sigterm_and_kill_9_of_taskexp_sweep(tmp_path):
    """The real command with training jobs: SIGTERM → exit 143, pending, workers gone; kill -9 → stale, workers gone."""
    db = tmp_path / "sweep.sqlite"
    grid = ("sweep", "--env", "planar-reach", "--nsr", "0", "--std", "1.0", "--seeds", "1", "--steps", "500000",
            "--workers", "1", "--db", db)
    for how in (signal.SIGTERM, signal.SIGKILL):
        process = taskexp(*grid)
        assert wait_until(lambda p=process: children(p.pid) and running_jobs(db), 120), how
        workers = children(process.pid)
        process.send_signal(how)
        _, err = process.communicate(timeout=60)
        assert wait_until(lambda w=workers: not any(alive(pid) for pid in w), GONE_WITHIN)
        [job] = Database(str(db), create=False).jobs()
        if how == signal.SIGTERM:
            assert process.returncode == 143 and err.strip().splitlines()[-1].startswith("error: terminated"), err
            assert job.status == "pending"
        else:
            assert job.status == "running" and Database(str(db), create=False).is_stale(job)


@pytest.mark.slow
def test_kill_9_of_taskexp_train_leaves_a_stale_reclaimable_row(tmp_path):
    db = tmp_path / "train.sqlite"
    process = taskexp("train", "--steps", "500000", "--db", db)
    assert wait_until(lambda: running_jobs(db), 120)
    process.kill()
    process.communicate(timeout=30)
    database = Database(str(db))
    [job] = database.jobs()
    assert database.is_stale(job) and database.claim_job(job.id) is Claim.CLAIMED
