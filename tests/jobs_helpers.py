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
