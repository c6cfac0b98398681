"""Red-team round 3 (issue 19, part 4): bad input and foreign or read-only files change nothing.

Each test names the defect it covers (1–8 of the round-3 list). Read-only commands open SQLite
read-only (``taskexp.storage.migrations.read_only_uri``): they create, change, checkpoint and delete
no file, also beside a hot or a garbage write-ahead log, and read databases in read-only folders.
Where the tests run as root (which file permissions do not stop), the read-only cases run the
command as the user ``nobody`` in another process.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from claims_helpers import add_entropy, add_runs
from proc_helpers import environment
from taskexp.errors import ConfigError
from taskexp.storage import Database

NOBODY = 65534
AS_ROOT = os.geteuid() == 0
READ_COMMANDS = [("jobs",), ("jobs", "--failed"), ("report", "--table", "entropy"),
                 ("report", "--table", "success", "--env", "planar-reach"),
                 ("sweep", "--dry-run", "--seeds", "2", "--nsr", "0", "--std", "1.0")]


def one_line_error(code, out, err, *fragments: str) -> None:
    assert code == 2, (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in out + err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def temporary_copies() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("taskexp-*")}


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A small schema-2 database (WAL mode, checkpointed: no -wal/-shm beside it)."""
    path = tmp_path_factory.mktemp("template") / "results.sqlite"
    db = Database(str(path))
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=[40.0, 50.0, 60.0])
    add_entropy(db, "planar-reach", "joint", 0.5, -3.0, 0.1, norm_scaling=None)
    db.close()
    assert sorted(p.name for p in path.parent.iterdir()) == ["results.sqlite"]
    return path


@pytest.fixture
def stored(template, tmp_path) -> Path:
    folder = tmp_path / "db"
    folder.mkdir()
    shutil.copyfile(template, folder / "results.sqlite")
    return folder / "results.sqlite"


@pytest.fixture
def public_folder():
    """A folder the user ``nobody`` can enter (pytest's own temporary folders are private to root)."""
    folder = Path(tempfile.mkdtemp(prefix="taskexp-test-r3-"))
    folder.chmod(0o755)
    yield folder
    for path in folder.rglob("*"):
        if path.is_dir():
            path.chmod(0o755)
    folder.chmod(0o755)
    shutil.rmtree(folder, ignore_errors=True)


def _as_nobody() -> list[str]:
    """The prefix that runs a command as ``nobody`` where the tests run as root (``setpriv``), else none."""
    if not AS_ROOT:
        return []
    prefix = ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]
    try:
        works = subprocess.run([*prefix, sys.executable, "-c", "import taskexp"], env=environment(),
                               capture_output=True, timeout=60, cwd="/").returncode == 0
    except OSError:
        works = False
    if not works:
        pytest.skip("running as root, and cannot run taskexp as nobody (setpriv) to test file permissions")
    return prefix


def run_unprivileged(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    """``taskexp ARGV`` in another process: as ``nobody`` where the tests run as root (whom permissions do not stop)."""
    env = environment(MPLCONFIGDIR=str(cwd), HOME=str(cwd))
    return subprocess.run([*_as_nobody(), sys.executable, "-m", "taskexp.cli.main", *map(str, argv)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=300)


def kill_writer_after_commit(path: Path, error: str = "hot") -> None:
    """A process commits a change into the WAL and dies without closing (no checkpoint): a hot WAL."""
    script = ("import os, sqlite3, sys\n"
              "c = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
              "c.execute('PRAGMA wal_autocheckpoint=0')\n"
              "c.execute('UPDATE jobs SET error = ? WHERE id = 1', (sys.argv[2],))\n"
              "os._exit(0)\n")
    subprocess.run([sys.executable, "-c", script, str(path), error], check=True)


def first_error(path: Path) -> str | None:
    db = Database(str(path), create=False)
    try:
        return db.jobs()[0].error
    finally:
        db.close()


# --- 1: a Std beyond the cap -------------------------------------------------------------------


@pytest.mark.parametrize("argv", [("train", "--std", "1e308", "--steps", "600"),
                                  ("sweep", "--std", "1e200", "--nsr", "0", "--seeds", "1", "--workers", "0"),
                                  ("sweep", "--std", "1e200", "--nsr", "0", "--seeds", "1", "--dry-run")])
def test_1_a_huge_std_is_refused_before_anything_is_stored(cli, stored, argv):
    before = files(stored.parent)
    one_line_error(*cli(*argv, "--db", stored), "--std", "at most 1000")
    assert files(stored.parent) == before


def test_1_run_config_caps_the_std():
    from taskexp.agents.config import MAX_STD, RunConfig

    assert RunConfig("planar-reach", "taas", MAX_STD, 0, 600, nsr=0.0).std == MAX_STD
    with pytest.raises(ConfigError, match="std must be at most"):
        RunConfig("planar-reach", "ppo", 1e200, 0, 600)


# --- 2: read-only commands open SQLite read-only --------------------------------------------------


def test_2_a_clean_wal_database_gets_no_wal_or_shm_files(cli, stored):
    before = files(stored.parent)
    for argv in READ_COMMANDS:
        code, out, err = cli(*argv, "--db", stored)
        assert code == 0, (argv, out, err)
        assert files(stored.parent) == before, argv


def test_2_a_hot_wal_is_read_and_neither_checkpointed_nor_deleted(cli, stored):
    kill_writer_after_commit(stored)
    assert {"results.sqlite-wal", "results.sqlite-shm"} <= set(files(stored.parent))
    before, copies = files(stored.parent), temporary_copies()
    for argv in READ_COMMANDS:
        code, out, err = cli(*argv, "--db", stored)
        assert code == 0, (argv, out, err)
    assert first_error(stored) == "hot"  # the committed change in the WAL is read
    assert files(stored.parent) == before  # main file, -wal and -shm byte-identical
    assert temporary_copies() == copies


def test_2_a_wal_without_its_index_is_read_from_a_copy(cli, stored):
    kill_writer_after_commit(stored)
    (stored.parent / "results.sqlite-shm").unlink()
    before, copies = files(stored.parent), temporary_copies()
    assert cli("jobs", "--db", stored)[0] == 0
    assert first_error(stored) == "hot"
    assert files(stored.parent) == before  # no -shm created, the WAL kept
    assert temporary_copies() == copies  # the recovered copy is removed


def test_2_a_garbage_wal_beside_a_good_database_is_left_alone(cli, stored):
    garbage = stored.parent / "results.sqlite-wal"
    garbage.write_bytes(bytes(range(256)) * 20)
    before = files(stored.parent)
    for argv in READ_COMMANDS:
        code, out, err = cli(*argv, "--db", stored)
        assert code == 0, (argv, out, err)
    assert first_error(stored) is None
    assert files(stored.parent) == before


def test_2_a_read_only_file_gets_no_side_files(template, public_folder):
    folder = public_folder / "db"
    folder.mkdir(mode=0o777)
    folder.chmod(0o777)  # the folder is writable, the file is not
    path = folder / "results.sqlite"
    shutil.copyfile(template, path)
    path.chmod(0o444)
    before = files(folder)
    for argv in READ_COMMANDS:
        done = run_unprivileged(*argv, "--db", path, cwd=public_folder)
        assert done.returncode == 0, (argv, done.stdout, done.stderr)
    assert files(folder) == before


# --- 3: a read-only folder ------------------------------------------------------------------------


@pytest.mark.parametrize("hot", [False, True], ids=["clean", "hot-wal"])
def test_3_a_database_in_a_read_only_folder_is_readable(template, public_folder, hot):
    folder = public_folder / "db"
    folder.mkdir()
    path = folder / "results.sqlite"
    shutil.copyfile(template, path)
    if hot:
        kill_writer_after_commit(path)
    for side in folder.iterdir():
        side.chmod(0o444)
    folder.chmod(0o555)
    before = files(folder)
    for argv in READ_COMMANDS:
        done = run_unprivileged(*argv, "--db", path, cwd=public_folder)
        assert done.returncode == 0, (argv, done.stdout, done.stderr)
        assert "damaged" not in done.stderr
    written = run_unprivileged("entropy", "--power", "0", "--configs", "3", "--samples", "5", "--db", path,
                               cwd=public_folder)
    one_line_error(written.returncode, written.stdout, written.stderr, "not writable")
    assert "damaged" not in written.stderr
    assert files(folder) == before


# --- 4: empty --db, paths that are not regular files ------------------------------------------------


def test_4_an_empty_db_option_is_an_error_not_the_default(cli, stored, monkeypatch, isolated_environment):
    monkeypatch.setenv("TASKEXP_DB", str(stored))
    before = files(stored.parent)
    for argv in (("jobs",), ("report", "--table", "entropy"), ("entropy", "--power", "0"),
                 ("sweep", "--dry-run", "--nsr", "0", "--seeds", "1")):
        one_line_error(*cli(*argv, "--db", ""), "--db")
        one_line_error(*cli(*argv, "--db", "  "), "--db")
    assert files(stored.parent) == before
    assert list(isolated_environment.iterdir()) == []  # no results/taskexp.sqlite


@pytest.mark.parametrize("kind", ["device", "directory", "fifo"])
def test_4_a_path_that_is_not_a_regular_file_is_refused(cli, monkeypatch, tmp_path, kind):
    if kind == "device":
        path = Path("/dev/null")
        assert not Path("/dev/null-journal").exists()
    elif kind == "directory":
        path = tmp_path / "folder.sqlite"
        path.mkdir()
    else:
        path = tmp_path / "fifo.sqlite"
        os.mkfifo(path)
    monkeypatch.setenv("TASKEXP_DB", str(path))
    around = sorted(p.name for p in path.parent.iterdir()) if kind != "device" else []
    for argv in (("entropy", "--power", "0", "--configs", "3", "--samples", "5"), ("jobs",)):
        one_line_error(*cli(*argv), str(path))
    assert not any(Path(f"/dev/null{suffix}").exists() for suffix in ("-journal", "-wal", "-shm"))
    if kind != "device":
        assert sorted(p.name for p in path.parent.iterdir()) == around


# --- 5: foreign files -------------------------------------------------------------------------------


def test_5_an_empty_file_of_another_application_is_not_adopted(cli, tmp_path):
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as connection:
        connection.execute("PRAGMA application_id = 1234")
    before = files(tmp_path)
    one_line_error(*cli("entropy", "--power", "0", "--configs", "3", "--samples", "5", "--db", path),
                   "another application")
    one_line_error(*cli("jobs", "--db", path), "another application")
    assert files(tmp_path) == before


def test_5_a_foreign_file_claiming_schema_1_is_refused_not_migrated(cli, tmp_path):
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as connection:
        connection.execute("CREATE TABLE meta (key TEXT, value TEXT)")
        connection.execute("INSERT INTO meta VALUES ('schema_version', '1')")
        connection.execute("CREATE TABLE jobs (name TEXT, state TEXT)")
        connection.execute("CREATE TABLE results (name TEXT, score REAL)")
        connection.execute("INSERT INTO jobs VALUES ('a', 'b')")
    before = files(tmp_path)
    for argv in (("entropy", "--power", "0", "--configs", "3", "--samples", "5"), ("jobs",),
                 ("report", "--table", "entropy")):
        one_line_error(*cli(*argv, "--db", path), "not a taskexp database")
    assert files(tmp_path) == before


# --- 6: strict JSON from entropy ----------------------------------------------------------------------


def _strict(text: str):
    def refuse(constant):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_6_too_few_samples_for_the_fitted_gaussian_are_refused(cli, stored):
    before = files(stored.parent)
    one_line_error(*cli("entropy", "--power", "0", "--samples", "2", "--configs", "5", "--db", stored),
                   "--samples", "at least 3")
    assert files(stored.parent) == before


@pytest.mark.parametrize("argv", [("--configs", "1", "--samples", "5"),
                                  ("--norm", "1e-300", "--configs", "4", "--samples", "5"),
                                  ("--configs", "2", "--samples", "3")])
def test_6_values_that_are_not_finite_are_null_in_strict_json(cli, tmp_path, argv):
    path = tmp_path / "e.sqlite"
    code, out, err = cli("entropy", "--power", "0", *argv, "--json", "--db", path)
    assert code == 0, (out, err)
    assert "Warning" not in err and "Traceback" not in err, err
    rows = _strict(out)
    assert rows and all(isinstance(row["entropy"], float) or row["entropy"] is None for row in rows)
    if "--norm" in argv:
        assert all(row["entropy"] is None for row in rows)
    if argv[:2] == ("--configs", "1"):
        assert all(row["ci95"] is None for row in rows)
    with sqlite3.connect(path) as connection:  # stored as strict JSON too
        for (data,) in connection.execute("SELECT data FROM results"):
            _strict(data)
    code, again, err = cli("entropy", "--power", "0", *argv, "--json", "--db", path)  # reused rows
    assert code == 0 and _strict(again) == rows, err


# --- 7: error messages and what an unreachable scheduler leaves -----------------------------------------


def test_7_an_unknown_job_kind_is_refused_naming_the_kinds(cli, stored):
    one_line_error(*cli("jobs", "--kind", "nope", "--db", stored), "--kind", "entropy", "train")
    assert cli("jobs", "--kind", "entropy", "--db", stored)[0] == 0


def test_7_a_tiny_std_names_std_not_norm(cli, stored):
    code, out, err = cli("entropy", "--nsr", "0", "--std", "1e-300", "--db", stored)
    one_line_error(code, out, err, "--std")
    assert "--norm" not in err


def test_7_an_unreachable_scheduler_creates_no_database(cli, isolated_environment, tmp_path):
    pytest.importorskip("distributed")
    path = tmp_path / "sweep" / "results.sqlite"
    for db in ((), ("--db", str(path))):
        one_line_error(*cli("sweep", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout",
                            "1", "--seeds", "1", "--nsr", "0", "--std", "1.0", *db), "scheduler")
    assert list(isolated_environment.iterdir()) == []
    assert not path.parent.exists()


# --- 8: help texts --------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [("jobs",), ("sweep",), ("train",), ("entropy",), ("report",), ("show",),
                                     ("plot",), ("plot", "curves"), ("plot", "bias"), ("plot", "entropy")])
def test_8_help_shows_switches_without_a_type_and_no_raw_markup(cli, command):
    code, out, err = cli(*command, "--help")
    assert code == 0, err
    assert "<bool>" not in out and "``" not in out, out
    if command == ("jobs",):
        assert "--failed" in out and "--kind" in out
