"""Sweeps on Dask: a LocalCluster, and a scheduler and workers started as separate OS processes.

Failure cases: a job that raises, a worker killed mid-job (retried by Dask; or, with no
retries allowed, failed and retried by the next sweep), a scheduler killed mid-sweep.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from taskexp.jobs.dask_executor import DaskJobExecutor, SchedulerLost
from taskexp.jobs.sweep import plan_sweep, run_sweep
from taskexp.storage import Database
from taskexp.storage.models import Job

TESTS = Path(__file__).resolve().parent
START_TIMEOUT_S = 60


def call_job(target: str, x: int, **options) -> dict:
    return {"kind": "call", "target": f"jobs_helpers:{target}", "x": x, "steps": 10, **options}


def statuses(db: Database) -> dict[int, str]:
    return {job.config["x"]: job.status for job in db.jobs(kind="call")}


def result_counts(db: Database) -> list[int]:
    return [len(done(db, job.key).results) for job in db.jobs(status="done")]


def done(db: Database, key: str) -> Job:
    """The finished job of ``key`` (there must be one)."""
    job = db.find_done(key)
    assert job is not None, key
    return job


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(TESTS.parent), str(TESTS), env.get("PYTHONPATH")) if p)
    env["OMP_NUM_THREADS"] = "1"
    return env


def _stop(process: subprocess.Popen) -> None:
    """Kill a process we started and everything it started (its own session)."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(10)


@contextmanager
def dask_processes(folder: Path, workers: int):
    """``dask scheduler`` and ``workers`` x ``dask worker --nthreads 1`` on localhost: yields (address, scheduler)."""
    from distributed import Client

    scheduler_file = folder / "scheduler.json"
    log = open(folder / "dask.log", "w")  # noqa: SIM115 - closed below
    started = []

    def start(*args: str) -> subprocess.Popen:
        started.append(subprocess.Popen([sys.executable, "-m", "dask", *args], env=_environment(), stdout=log,
                                        stderr=subprocess.STDOUT, start_new_session=True))
        return started[-1]

    try:
        scheduler = start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                          "--scheduler-file", str(scheduler_file))
        deadline = time.monotonic() + START_TIMEOUT_S
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            assert time.monotonic() < deadline and scheduler.poll() is None, "dask scheduler did not start"
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        for i in range(workers):
            start("worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--name", f"w{i}",
                  "--death-timeout", "10")
        with Client(address, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=START_TIMEOUT_S)
        yield address, scheduler
    finally:
        for process in reversed(started):
            _stop(process)
        log.close()


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory):
    """A scheduler and two single-threaded workers, each its own OS process; yields the address."""
    with dask_processes(tmp_path_factory.mktemp("dask"), workers=2) as (address, _):
        yield address


def test_local_cluster_sweep_stores_outcomes_reports_progress_and_fails_a_job_whose_worker_died(
        tmp_db, tmp_path, two_workers):
    db = Database(tmp_db)
    configs = [call_job("succeed", 0), call_job("fail", 1), call_job("slow_progress", 2, sleep=1.5),
               call_job("crash_once", 3, marker=str(tmp_path / "crashed")), call_job("succeed", 4)]
    seen: list[int] = []
    executor = DaskJobExecutor(workers=2, allowed_failures=0)  # no retries: a worker's death fails its job
    assert executor.capacity == 2
    status = run_sweep(db, plan_sweep(db, configs), executor, poll_seconds=0.1,
                       on_update=lambda s: seen.append(s.running_steps))
    assert statuses(db) == {0: "done", 1: "failed", 2: "done", 3: "failed", 4: "done"}
    assert (status.done, status.failed) == (3, 2)
    errors = {job.config["x"]: job.error for job in db.jobs(status="failed")}
    assert "RuntimeError: job 1 failed on purpose" in errors[1]
    assert "Dask worker died while running this job" in errors[3]
    assert 5 in seen  # the half-way report of job 2 reached the display while it ran
    assert result_counts(db) == [1, 1, 1]
    retry = plan_sweep(db, configs)  # the next sweep (here on the other cluster) runs the failed jobs again
    assert sorted(config["x"] for _, config in retry.todo) == [1, 3]
    run_sweep(db, retry, DaskJobExecutor(two_workers), poll_seconds=0.1)
    assert statuses(db) == {0: "done", 1: "failed", 2: "done", 3: "done", 4: "done"}
    assert len(db.jobs()) == 5 and result_counts(db) == [1, 1, 1, 1]


def test_worker_process_killed_mid_job_is_retried_by_dask_and_stored_once(tmp_db, tmp_path, two_workers):
    db = Database(tmp_db)
    pid_file = tmp_path / "pids"
    configs = [call_job("pid_then_sleep", 0, pid_file=str(pid_file), sleep=2.0), call_job("succeed", 1),
               call_job("succeed", 2)]
    killed: list[int] = []

    def kill_the_worker_of_job_0(_status) -> None:
        if not killed and pid_file.exists() and pid_file.read_text().strip():
            killed.append(int(pid_file.read_text().split()[0]))
            os.kill(killed[0], signal.SIGKILL)  # a `dask worker` process started by this test

    status = run_sweep(db, plan_sweep(db, configs), DaskJobExecutor(two_workers), poll_seconds=0.1,
                       on_update=kill_the_worker_of_job_0)
    assert killed, "job 0 never started"
    assert (status.done, status.failed) == (3, 0)
    assert statuses(db) == {0: "done", 1: "done", 2: "done"}
    attempts = [int(pid) for pid in pid_file.read_text().split()]
    assert len(attempts) == 2 and attempts[0] == killed[0] != attempts[1]  # ran again, in another process
    job_0 = db.find_done(db.jobs(kind="call")[0].key)
    assert [r.data for r in job_0.results] == [{"x": 0, "pid": attempts[1]}]  # the retry's rows, once
    assert len(db.jobs()) == 3 and result_counts(db) == [1, 1, 1]


def test_dask_sweep_gives_the_numbers_of_the_process_pool(cli, tmp_path, two_workers):
    """Real tiny training runs through the CLI: the same seeds give the same rows on both executors."""
    grid = ["sweep", "--env", "planar-reach", "--method", "taas", "--std", "1.0", "--nsr", "50", "--seeds", 2,
            "--steps", 3000]
    pool, dask = tmp_path / "pool.sqlite", tmp_path / "dask.sqlite"
    assert cli(*grid, "--executor", "processes", "--workers", 2, "--db", pool)[0] == 0
    code, out, _ = cli(*grid, "--executor", "dask", "--scheduler", two_workers, "--db", dask)
    assert code == 0 and "2 of 2 done, 0 failed" in out

    def stored(path: Path) -> dict[str, list]:
        db = Database(str(path))
        return {job.key: [(r.kind, r.data) for r in done(db, job.key).results if r.kind != "summary"]
                for job in db.jobs(status="done")}

    from_pool, from_dask = stored(pool), stored(dask)
    assert len(from_pool) == 2 and {kind for rows in from_pool.values() for kind, _ in rows} >= {"eval", "curve"}
    assert from_dask == from_pool


def test_killed_scheduler_ends_the_sweep_keeping_finished_jobs(tmp_db, tmp_path):
    db = Database(tmp_db)
    pid_file = tmp_path / "pids"
    configs = [call_job("succeed", 0), call_job("pid_then_sleep", 1, pid_file=str(pid_file), sleep=60),
               call_job("succeed", 2)]
    with dask_processes(tmp_path, workers=1) as (address, scheduler):

        def kill_the_scheduler(status) -> None:
            if status.done == 1 and pid_file.exists() and scheduler.poll() is None:
                _stop(scheduler)

        started = time.monotonic()
        with pytest.raises(SchedulerLost, match="lost the Dask scheduler"):
            run_sweep(db, plan_sweep(db, configs), DaskJobExecutor(address), poll_seconds=0.1,
                      on_update=kill_the_scheduler)
        assert time.monotonic() - started < 30  # not the 60 s of job 1
    assert statuses(db) == {0: "done", 1: "pending", 2: "pending"}
    assert db.jobs(status="pending")[0].error == "interrupted"
    assert result_counts(db) == [1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(("options", "message"), [
    (["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler is only used by the dask executor"),
    (["--executor", "dask", "--workers", "0"], "--workers must lie in [1, 256] for the dask executor, got 0"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"], "--workers does not apply"),
    (["--executor", "spark"], "--executor must be processes or dask, got 'spark'"),
    (["--executor", "dask", "--scheduler", "nonsense"], "--scheduler 'nonsense' is not an address such as tcp://"),
    (["--executor", "dask", "--connect-timeout", "0"], "--connect-timeout must be a positive number of seconds"),
    (["--workers", "-1"], "--workers must lie in [0, 256] for the processes executor, got -1"),
])
def test_bad_executor_options_are_one_line_errors(cli, tmp_db_path, options, message):
    code, out, err = cli("sweep", "--seeds", 1, "--steps", 3000, "--db", tmp_db_path, *options)
    assert code == 2 and out == ""
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not tmp_db_path.exists() or Database(str(tmp_db_path)).jobs() == []


def test_unreachable_scheduler_is_a_one_line_error_and_records_nothing(cli, tmp_db_path):
    address = f"tcp://127.0.0.1:{_free_port()}"
    started = time.monotonic()
    code, _, err = cli("sweep", "--seeds", 1, "--steps", 3000, "--db", tmp_db_path, "--executor", "dask",
                       "--scheduler", address, "--connect-timeout", "0.5")
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"error: cannot reach the Dask scheduler at {address} within 0.5 s")
    assert time.monotonic() - started < 10
    assert Database(str(tmp_db_path)).jobs() == []


def test_a_worker_with_other_versions_is_named_and_runs_nothing():
    from taskexp.jobs.dask_executor import provenance, provenance_mismatch

    here = provenance()
    assert provenance_mismatch(here) is None
    assert provenance_mismatch({**here, "git commit": None, "not-installed-here": "1.0"}) is None  # unknown: no claim
    message = provenance_mismatch({**here, "torch": "0.0.1"})
    assert f"torch {here['torch']} (coordinator: 0.0.1)" in message and "install" in message


def test_executor_spec_names_neutral_fields():
    from taskexp.errors import ConfigError
    from taskexp.jobs.executor_spec import ExecutorSpec

    with pytest.raises(ConfigError, match=r"^connect_timeout must be a positive") as caught:
        ExecutorSpec("dask", connect_timeout=float("nan"))
    assert caught.value.field == "connect_timeout"
    default = ExecutorSpec().build()
    assert type(default).__name__ == "ProcessPoolJobExecutor" and default.capacity == 2  # two local processes
    default.shutdown()
