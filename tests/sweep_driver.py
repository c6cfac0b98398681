"""A sweep of ``call`` jobs in its own process, for the two-process and signal tests.

    python tests/sweep_driver.py DB CONFIGS_JSON_FILE [--workers N]

Plans and runs the jobs like ``taskexp sweep`` (same planning, claiming, run loop and
SIGTERM handling), prints ``done=<n> failed=<n> elsewhere=<n> total=<n>`` and exits 0; on
SIGTERM it prints one ``error:`` line and exits 143; on Ctrl-C 130; on a TaskexpError 2.
"""

from __future__ import annotations

import argparse
import json
import sys


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("db")
    parser.add_argument("configs")
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()

    from taskexp.cli.main import Terminated, sigterm_as_exception
    from taskexp.errors import TaskexpError
    from taskexp.jobs.executor import InlineExecutor, ProcessPoolJobExecutor
    from taskexp.jobs.sweep import plan_sweep, run_sweep
    from taskexp.storage import Database

    with open(args.configs) as handle:
        configs = json.load(handle)
    try:
        with sigterm_as_exception():
            db = Database(args.db)
            plan = plan_sweep(db, configs)
            executor = ProcessPoolJobExecutor(args.workers) if args.workers else InlineExecutor()
            status = run_sweep(db, plan, executor, poll_seconds=0.05, recheck_seconds=0.2)
    except Terminated:
        print("error: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except TaskexpError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"done={status.done} failed={status.failed} elsewhere={status.elsewhere} total={status.total}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
