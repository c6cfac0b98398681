"""Build ``tests/data/schema1.sqlite``: a small results database written by taskexp's schema-1 code.

This script documents how the committed fixture was made; it only works with the schema-1
code (commit 6d13bec, before schema v2), e.g. from a checkout of that commit::

    PYTHONPATH=$PWD python tests/data/make_schema1_fixture.py tests/data/schema1.sqlite

It writes: a 2-seed by 2-NSR TAAS grid and one PPO run (3,000 steps each), one TAAS run with
a three-point learning curve, eight local entropy rows (one measured twice with ``--force``,
so one key has two finished jobs), one global entropy row pair, and one failed, one pending
and one interrupted (``running``, no owner) job.
"""

from __future__ import annotations

import sys
from pathlib import Path


def cli(*argv: str) -> None:
    from taskexp.cli.main import main

    try:
        main(list(argv))
    except SystemExit as exc:
        assert exc.code == 0, (argv, exc.code)


def build(path: Path) -> None:
    import torch

    from taskexp.agents.config import RunConfig
    from taskexp.agents.train import train
    from taskexp.jobs.cached import run_cached
    from taskexp.storage import Database

    torch.set_num_threads(1)
    db = str(path)
    small = ("--configs", "8", "--samples", "10", "--db", db)
    cli("sweep", "--env", "planar-reach", "--nsr", "0,50", "--std", "1.0", "--seeds", "2", "--steps", "3000",
        "--workers", "0", "--db", db)
    cli("train", "--method", "ppo", "--std", "1.0", "--seed", "0", "--steps", "3000", "--db", db)
    curve_run = RunConfig("planar-reach", "taas", std=0.5, nsr=90.0, power=0.0, seed=0, steps=6000, curve_every=1)
    run_cached(Database(db), curve_run.to_config(), lambda: train(curve_run), seed=0)
    cli("entropy", "--power", "-1..1", *small)
    cli("entropy", "--nsr", "0,90", *small)
    cli("entropy", "--power", "0", "--force", *small)
    cli("entropy", "--scope", "global", "--power", "0", "--configs", "4", "--samples", "2", "--horizon", "20",
        "--db", db)
    database = Database(db)
    failed = RunConfig("planar-reach", "taas", std=1.0, nsr=0.0, power=0.0, seed=5, steps=3000).to_config()
    database.fail_job(database.add_job(failed, seed=5), "RuntimeError: exploded on purpose")
    pending = RunConfig("planar-reach", "taas", std=1.0, nsr=0.0, power=0.0, seed=6, steps=3000).to_config()
    database.add_job(pending, seed=6)
    running = RunConfig("planar-reach", "taas", std=1.0, nsr=0.0, power=0.0, seed=7, steps=3000).to_config()
    database.start_job(running, seed=7)


if __name__ == "__main__":
    target = Path(sys.argv[1])
    if target.exists():
        sys.exit(f"{target} exists; remove it first")
    build(target)
