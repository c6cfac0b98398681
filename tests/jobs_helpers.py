"""Job functions for the executor tests (run as ``{"kind": "call", "target": "jobs_helpers:..."}``)."""

import os


def succeed(config, progress):
    if progress:
        progress(config.get("steps", 0))
    return [("value", {"x": config["x"]})]


def fail(config, progress):
    raise RuntimeError(f"job {config['x']} failed on purpose")


def crash(config, progress):
    os._exit(3)  # a worker killed mid-job


def interrupt(config, progress):
    raise KeyboardInterrupt
