"""Shared fixtures.

Every test runs in its own empty working directory with ``$TASKEXP_DB`` unset, so the
default database ``results/taskexp.sqlite`` (and any figure a test writes) lands in a
temporary folder and never in the repository or a user's results; and with ``$COLUMNS`` set to
200, the width terminal reports have when written to a file (pytest-xdist's workers inherit
``COLUMNS=80``, which would make the golden reports wrap; a test of the 80-column layout sets it).

Hypothesis runs derandomized by default (profile ``fixed``: the same examples on every run, so a
CI result does not depend on luck); ``HYPOTHESIS_PROFILE=explore`` searches with fresh random
examples and more of them, which is how new counterexamples are found before they land.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def isolated_environment(tmp_path, monkeypatch):
    """Run in ``tmp_path/work`` with ``$TASKEXP_DB`` unset and ``$COLUMNS`` = 200."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.delenv("TASKEXP_DB", raising=False)
    monkeypatch.setenv("COLUMNS", "200")
    monkeypatch.chdir(work)
    return work


@pytest.fixture
def tmp_db_path(tmp_path):
    """Path of a (not yet existing) SQLite results database in the test's temp folder."""
    return tmp_path / "results.sqlite"


@pytest.fixture
def tmp_db(tmp_db_path):
    """SQLAlchemy URL of a fresh SQLite results database in the test's temp folder."""
    return f"sqlite:///{tmp_db_path}"


@pytest.fixture
def cli(capsys):
    """Run ``taskexp`` in-process: ``cli("entropy", "--json", ...) -> (exit_code, stdout, stderr)``."""
    from taskexp.cli.main import main

    def run(*argv: str):
        capsys.readouterr()  # drop anything printed before
        code: int | None
        try:
            main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        else:  # main() always ends with sys.exit
            code = None
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return run


@pytest.fixture
def rng():
    return np.random.default_rng(20240601)
