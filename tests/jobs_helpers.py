"""Job functions for the executor tests (run as ``{"kind": "call", "target": "jobs_helpers:..."}``)."""

import os
import time


def succeed(config, progress):
    time.sleep(config.get("sleep", 0))
    if progress:
        progress(config.get("steps", 0))
    return [("value", {"x": config["x"]})]


def fail(config, progress):
    raise RuntimeError(f"job {config['x']} failed on purpose")


def crash(config, progress):
    time.sleep(config.get("sleep", 0))
    os._exit(3)  # a worker killed mid-job


def interrupt(config, progress):
    raise KeyboardInterrupt


def succeed_group(configs, progress):
    """A task of several ``call`` jobs (``group_target``): one value row per member."""
    if progress:
        progress(sum(config.get("steps", 0) for config in configs))
    return [[("value", {"x": config["x"], "group": len(configs)})] for config in configs]


def crash_group(configs, progress):
    os._exit(3)  # a worker killed mid-task


def logged(config, progress):
    """Append this job's ``x`` and pid to ``config["log"]`` (one line per execution), then succeed."""
    with open(config["log"], "a") as handle:
        handle.write(f"{config['x']} {os.getpid()}\n")
    return succeed(config, progress)


def block(config, progress):
    """Write ``config["marker"]`` (this pid), then wait until ``config["release"]`` exists (at most 120 s)."""
    from pathlib import Path

    Path(config["marker"]).write_text(str(os.getpid()))
    deadline = time.monotonic() + 120
    while not Path(config["release"]).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    return [("value", {"x": config["x"]})]


def hold_lock_then_succeed(config, progress):
    """Start another process that holds the database's write lock for ``config["hold"]`` seconds, then succeed.

    The job returns once the lock is taken, so storing its result meets the locked database.
    """
    import subprocess
    import sys
    from pathlib import Path

    ready = Path(config["ready"])
    subprocess.Popen([sys.executable, __file__, "hold-lock", config["db"], str(config["hold"]), str(ready)])
    deadline = time.monotonic() + 30
    while not ready.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    return [("value", {"x": config["x"]})]


def hold_write_lock(db_path: str, seconds: float, ready: str) -> None:
    """Hold SQLite's write lock on ``db_path`` (BEGIN IMMEDIATE) for ``seconds``; create ``ready`` once held."""
    import sqlite3
    from pathlib import Path

    connection = sqlite3.connect(db_path, isolation_level=None)
    connection.execute("BEGIN IMMEDIATE")
    Path(ready).write_text("locked")
    time.sleep(seconds)
    connection.execute("ROLLBACK")
    connection.close()


def slow_progress(config, progress):
    """Report half the steps, sleep, report all of them: a job whose progress can be watched."""
    if progress:
        progress(config["steps"] // 2)
    time.sleep(config.get("sleep", 0))
    if progress:
        progress(config["steps"])
    return [("value", {"x": config["x"]})]


def pid_then_sleep(config, progress):
    """Append this process's id to ``config["pid_file"]``, then sleep: a job to kill mid-run."""
    with open(config["pid_file"], "a") as file:
        file.write(f"{os.getpid()}\n")
    if progress:
        progress(1)
    time.sleep(config.get("sleep", 0))
    return [("value", {"x": config["x"], "pid": os.getpid()})]


def crash_once(config, progress):
    """Kill its worker on the first attempt (marker file absent), succeed on the next."""
    if not os.path.exists(config["marker"]):
        open(config["marker"], "w").close()
        os._exit(3)
    return [("value", {"x": config["x"]})]


if __name__ == "__main__":
    import sys

    if sys.argv[1] == "hold-lock":
        hold_write_lock(sys.argv[2], float(sys.argv[3]), sys.argv[4])


def rows_of(db, job_id: int) -> dict[str, list[dict]]:
    """The result rows of job ``job_id`` of ``db`` by kind, in their stored order."""
    job = db.job(job_id)
    assert job is not None
    found: dict[str, list[dict]] = {}
    for result in job.results:
        found.setdefault(result.kind, []).append(result.data)
    return found
