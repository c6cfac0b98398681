"""Helpers for tests that run taskexp in other processes (no psutil: /proc and ``os.kill(pid, 0)``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
DRIVER = TESTS / "sweep_driver.py"


def environment(**extra: str) -> dict[str, str]:
    """This environment with the worktree and ``tests/`` (for ``jobs_helpers``) first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TESTS), env.get("PYTHONPATH", "")])
    env.pop("TASKEXP_DB", None)
    env.update(extra)
    return env


def taskexp(*argv: str, **popen) -> subprocess.Popen:
    """Start ``taskexp ARGV`` (``python -m taskexp.cli.main``) in another process."""
    return subprocess.Popen([sys.executable, "-m", "taskexp.cli.main", *map(str, argv)], env=environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def driver(db: Path, configs: list[dict], workers: int = 0, **extra_env: str) -> subprocess.Popen:
    """Start ``tests/sweep_driver.py`` on ``configs`` in another process."""
    spec = db.parent / f"configs-{time.monotonic_ns()}.json"
    spec.write_text(json.dumps(configs))
    return subprocess.Popen([sys.executable, str(DRIVER), str(db), str(spec), "--workers", str(workers)],
                            env=environment(**extra_env), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in ("Z", "X")


def children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def wait_until(condition: Callable[[], object], timeout: float, interval: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return bool(condition())
