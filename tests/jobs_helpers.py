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
