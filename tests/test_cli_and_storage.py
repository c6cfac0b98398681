"""The ``taskexp`` command line and the results database, run in-process.

``cli`` (tests/conftest.py) calls ``taskexp.cli.main.main(argv)`` and returns
``(exit_code, stdout, stderr)``; every test works in its own temporary directory.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taskexp.cli.ranges import parse_values
from taskexp.errors import TaskexpError
from taskexp.storage import SCHEMA_VERSION, Database

ROW_KEYS = {"method", "power", "nsr", "scope", "norm", "rms_action_norm", "entropy", "ci95", "analytic"}
SMALL = ("--configs", "8", "--samples", "10")


def assert_one_line_error(code, out, err, contains: str | None = None):
    assert code == 2, (code, out, err)
    assert err.startswith("error: "), repr(err)
    assert err.count("\n") == 1 and err.endswith("\n"), repr(err)
    assert "Traceback" not in err + out
    if contains is not None:
        assert contains in err, repr(err)


# --- entropy --json -----------------------------------------------------------------------


def test_entropy_json_rows(cli, tmp_db):
    code, out, err = cli("entropy", "--power", "-1..1", "--json", "--configs", "20", "--samples", "20", "--db", tmp_db)
    assert code == 0, err
    rows = json.loads(out)
    assert isinstance(rows, list) and len(rows) == 1 + 5  # joint + p ∈ {-1, -0.5, 0, 0.5, 1}
    for row in rows:
        assert set(row) == ROW_KEYS | {"norm_scaling"}
        assert row["norm_scaling"] == (None if row["method"] == "joint" else "mean")  # the default
        assert row["scope"] == "local" and row["norm"] == 0.5 and row["nsr"] is None
        assert math.isfinite(row["entropy"]) and row["ci95"] > 0 and math.isfinite(row["analytic"])
        # E‖u‖² = 0.5 before clipping; clipping at π barely matters at this norm.
        assert row["rms_action_norm"] == pytest.approx(math.sqrt(0.5), rel=0.15)
    assert rows[0]["method"] == "joint" and rows[0]["power"] is None
    assert [r["method"] for r in rows[1:]] == ["jacobian"] * 5
    assert [r["power"] for r in rows[1:]] == [-1.0, -0.5, 0.0, 0.5, 1.0]
    # Same configurations for every method (same seed): the closed forms obey eq. 4.4 exactly.
    p0 = next(r for r in rows if r["power"] == 0.0)
    assert p0["analytic"] - rows[0]["analytic"] == pytest.approx(math.log(2), abs=1e-9)
    assert "6 rows: 6 measured, 0 reused" in err


def test_entropy_nsr_json_rows(cli, tmp_db):
    code, out, err = cli("entropy", "--nsr", "0,90,100", "--json", *SMALL, "--db", tmp_db)
    assert code == 0, err
    rows = json.loads(out)
    assert [(r["method"], r["power"], r["nsr"]) for r in rows] == [("taas", 0.0, 0.0), ("taas", 0.0, 90.0),
                                                                  ("taas", 0.0, 100.0)]
    assert all(r["norm"] == 4.0 for r in rows)  # n σ_old² with σ_old = 1


def test_entropy_global_scope(cli, tmp_db):
    code, out, err = cli("entropy", "--scope", "global", "--power", "0", "--configs", "4", "--samples", "2",
                         "--horizon", "20", "--json", "--db", tmp_db)
    assert code == 0, err
    rows = json.loads(out)
    assert [r["scope"] for r in rows] == ["global", "global"]
    assert all(r["analytic"] is None and 0 < r["entropy"] <= math.log(400) for r in rows)


def test_default_database_goes_to_the_working_directory(cli, isolated_environment):
    code, _, err = cli("entropy", "--power", "0", *SMALL)
    assert code == 0, err
    assert (isolated_environment / "results" / "taskexp.sqlite").is_file()


def test_taskexp_db_environment_variable(cli, monkeypatch, tmp_path, isolated_environment):
    target = tmp_path / "elsewhere" / "env.sqlite"
    monkeypatch.setenv("TASKEXP_DB", str(target))
    code, _, err = cli("entropy", "--power", "0", *SMALL)
    assert code == 0, err
    assert target.is_file() and not (isolated_environment / "results").exists()
    assert len(Database(str(target)).jobs()) == 2


# --- value ranges -------------------------------------------------------------------------


@pytest.mark.parametrize("text,expected", [
    ("-1..2", [-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0]),
    ("-1..1:0.25", [-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0]),
    ("0..1:0.3", [0.0, 0.3, 0.6, 0.9]),  # the end need not be on the grid
    ("0..0.3:0.1", [0.0, 0.1, 0.2, 0.3]),  # 0.3/0.1 = 2.9999999999999996 must still include 0.3
    ("0.1..2:0.1", [round(0.1 * k, 12) for k in range(1, 21)]),
    ("2..2", [2.0]),
    ("1,2,3", [1.0, 2.0, 3.0]),
    ("0,50,90,99.9,100", [0.0, 50.0, 90.0, 99.9, 100.0]),
    ("0.5", [0.5]),
    (" -3 ", [-3.0]),
    ("1e-1", [0.1]),
])
def test_parse_values(text, expected):
    assert parse_values(text) == pytest.approx(expected, abs=1e-12)
    assert len(parse_values(text)) == len(expected)


def test_parse_values_default_step():
    assert parse_values("0..1", default_step=0.25) == [0.0, 0.25, 0.5, 0.75, 1.0]


@pytest.mark.parametrize("text", ["", "  ", "1..", "..2", "a..b", "1..0", "1..2:0", "1..2:-0.5", "1..2:x",
                                  "1,a", "1,,2", "1..2,3", "nan", "inf", "1..inf", "abc"])
def test_parse_values_errors(text):
    with pytest.raises(TaskexpError):
        parse_values(text)


@settings(max_examples=60, deadline=None)
@given(start=st.integers(-20, 20), length=st.integers(0, 40), step=st.sampled_from([0.1, 0.25, 0.5, 1.0, 3.0]))
def test_property_ranges_are_inclusive_arithmetic_progressions(start, length, step):
    start, stop = start / 4, start / 4 + length / 8
    values = parse_values(f"{start}..{stop}:{step}")
    assert values[0] == pytest.approx(start)
    np.testing.assert_allclose(np.diff(values), step, atol=1e-9)
    assert values[-1] <= stop + 1e-9 < values[-1] + step  # last value on or below the end, no value missing
    assert len(values) == math.floor((stop - start) / step + 1e-9) + 1


# --- error paths --------------------------------------------------------------------------


@pytest.mark.parametrize("args,message", [
    (["entropy", "--power", "1.."], "malformed"),
    (["entropy", "--power", "a..b"], "malformed"),
    (["entropy", "--power", "1..0"], "malformed"),
    (["entropy", "--power", "1..2:0"], "malformed"),
    (["entropy", "--nsr", "0,x"], "malformed"),
    (["entropy", "--norm", "1..0"], "malformed"),
    (["entropy", "--env", "no-such-env"], "unknown env"),
    (["entropy", "--configs", "0"], "--configs"),
    (["entropy", "--configs", "-3"], "--configs"),
    (["entropy", "--samples", "0"], "--samples"),
    (["entropy", "--samples", "-1"], "--samples"),
    (["entropy", "--samples", "1"], "--samples"),
    (["entropy", "--norm", "-1"], "--norm"),
    (["entropy", "--norm", "0"], "--norm"),
    (["entropy", "--power", "0", "--nsr", "50"], "--power"),
    (["entropy", "--nsr", "120"], "--nsr"),
    (["entropy", "--scope", "sideways"], "--scope"),
    (["entropy", "--std", "0", "--nsr", "50"], "--std"),
    (["entropy", "--scope", "global", "--horizon", "0"], "--horizon"),
    (["entropy", "--power", "1e308"], "--power"),
    (["entropy", "--seed", "-1"], "--seed"),
    (["entropy", "--seed", "99999999999999999999"], "--seed"),
    (["entropy", "--norm-scaling", "median"], "--norm-scaling"),
    (["entropy", "--nsr", "50", "--std", "inf"], "--std"),
    (["entropy", "--nsr", "50", "--std", "nan"], "--std"),
    (["entropy", "--norm", "nan"], "finite"),
    (["entropy", "--scope", "global", "--bins", "0"], "--bins"),
    (["entropy", "--configs", "many"], None),  # click usage error
    (["entropy", "--no-such-option"], None),
    (["no-such-command"], None),
    (["report", "--format", "xml"], "format"),
    (["report", "--table", "nope"], "table"),
    (["plot", "entropy"], "--out"),  # required option missing
    (["plot", "entropy", "--out", "x.png", "--norm-scaling", "median"], "--norm-scaling"),
    (["report", "--table", "success", "--env", "planar-reach", "--steps", "0"], "--steps"),
])
def test_cli_errors_are_one_line_with_exit_code_2(cli, tmp_db_path, args, message):
    code, out, err = cli(*args, "--db", str(tmp_db_path)) if args[0] != "no-such-command" else cli(*args)
    assert_one_line_error(code, out, err, message)
    if args[0] == "entropy":  # a rejected command leaves no database behind
        assert not tmp_db_path.exists()


@pytest.mark.parametrize("norm", ["nan", "inf", "0"])
def test_plot_samples_rejects_bad_norms(cli, norm):
    assert_one_line_error(*cli("plot", "samples", "--out", "x.png", "--norm", norm), "--norm")


def test_report_without_a_database(cli, tmp_path):
    code, out, err = cli("report", "--db", str(tmp_path / "missing.sqlite"))
    assert_one_line_error(code, out, err, "no database")
    assert not (tmp_path / "missing.sqlite").exists()


def test_report_of_an_empty_database(cli, tmp_db):
    Database(tmp_db)
    assert_one_line_error(*cli("report", "--db", tmp_db), "no entropy measurements")


@pytest.mark.parametrize("where", ["under-file", "under-file-deep", "proc"])
def test_unwritable_database_path(cli, tmp_path, where):
    regular = tmp_path / "regular-file"
    regular.write_text("not a folder")
    db = {"under-file": regular / "x.sqlite", "under-file-deep": regular / "a" / "b.sqlite",
          "proc": Path("/proc/taskexp-test-does-not-exist.sqlite")}[where]
    if where == "proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc")
    assert_one_line_error(*cli("entropy", "--power", "0", *SMALL, "--db", str(db)))
    assert regular.read_text() == "not a folder"


def test_database_that_is_not_sqlite_is_refused_and_left_unchanged(cli, tmp_path):
    path = tmp_path / "garbage.sqlite"
    garbage = np.random.default_rng(0).bytes(4096)
    path.write_bytes(garbage)
    assert_one_line_error(*cli("entropy", "--power", "0", *SMALL, "--db", str(path)))
    assert_one_line_error(*cli("report", "--db", str(path)))
    assert path.read_bytes() == garbage


def test_database_of_a_newer_schema_is_refused_and_left_unchanged(cli, tmp_path):
    path = tmp_path / "future.sqlite"
    code, _, err = cli("entropy", "--power", "0", *SMALL, "--db", str(path))
    assert code == 0, err
    with sqlite3.connect(path) as connection:
        assert connection.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == (
            str(SCHEMA_VERSION),)
        connection.execute("UPDATE meta SET value = '999' WHERE key = 'schema_version'")
    connection.close()
    before = path.read_bytes()
    for args in (["entropy", "--power", "0,1", *SMALL], ["entropy", "--power", "0", *SMALL, "--force"], ["report"]):
        assert_one_line_error(*cli(*args, "--db", str(path)), "999")
    assert path.read_bytes() == before
    with pytest.raises(TaskexpError, match="newer"):
        Database(str(path))


# --- database round trip --------------------------------------------------------------------


def _csv_rows(text):
    return list(csv.DictReader(io.StringIO(text)))


def test_round_trip_reuse_and_force(cli, tmp_db):
    args = ("entropy", "--power", "0,1", "--json", *SMALL, "--db", tmp_db)
    code, out, err = cli(*args)
    assert code == 0, err
    first = json.loads(out)
    assert "3 rows: 3 measured, 0 reused" in err

    code, report, err = cli("report", "--table", "entropy", "--format", "csv", "--db", tmp_db)
    assert code == 0, err
    stored = _csv_rows(report)
    assert len(stored) == 3
    assert [(r["method"], r["power"]) for r in stored] == [("joint", ""), ("jacobian", "0.0"), ("jacobian", "1.0")]
    for row, measured in zip(stored, first, strict=True):
        assert float(row["entropy"]) == pytest.approx(measured["entropy"], abs=1e-12)
        assert float(row["ci95"]) == pytest.approx(measured["ci95"], abs=1e-12)
        assert row["env"] == "planar-reach" and row["configs"] == "8" and row["samples"] == "10"

    code, out, err = cli(*args)  # identical configuration: reused, identical numbers
    assert code == 0 and "0 measured" in err and "3 reused" in err
    assert json.loads(out) == first
    assert len(Database(tmp_db).jobs()) == 3

    code, out, err = cli(*args, "--force")  # measured again; the old jobs stay
    assert code == 0 and "3 measured, 0 reused" in err
    assert json.loads(out) == first  # same seed → same numbers
    jobs = Database(tmp_db).jobs()
    assert len(jobs) == 6 and len({job.key for job in jobs}) == 3
    assert all(job.status == "done" for job in jobs)
    # The report shows the newest job per configuration only.
    assert len(_csv_rows(cli("report", "--format", "csv", "--db", tmp_db)[1])) == 3

    code, out, err = cli("entropy", "--power", "0,1", "--json", *SMALL, "--seed", "7", "--db", tmp_db)
    assert code == 0 and "3 measured" in err  # another seed is another configuration
    assert json.loads(out) != first
    assert len(Database(tmp_db).jobs()) == 9


def test_job_rows_carry_provenance(cli, tmp_db):
    code, _, err = cli("entropy", "--power", "0.5", *SMALL, "--seed", "11", "--db", tmp_db)
    assert code == 0, err
    jobs = Database(tmp_db).jobs(kind="entropy")
    assert len(jobs) == 2
    for job in jobs:
        config = job.config
        assert isinstance(config, dict)
        assert config["kind"] == "entropy" and config["env"] == "planar-reach" and config["scope"] == "local"
        assert (config["configs"], config["samples"], config["seed"], config["norm"]) == (8, 10, 11, 0.5)
        canonical = json.dumps(config, sort_keys=True, separators=(",", ":"))
        assert job.key == hashlib.sha256(canonical.encode()).hexdigest()
        assert len(job.key) == 64 and all(c in "0123456789abcdef" for c in job.key)
        assert job.status == "done" and job.error is None
        assert job.started_at is not None and job.finished_at is not None
        assert job.created_at <= job.started_at <= job.finished_at
        assert job.seed == 11
        assert isinstance(job.versions, dict) and job.versions["numpy"] == np.__version__
        results = Database(tmp_db).find_done(job.key).results
        assert len(results) == 1 and results[0].kind == "entropy"
        assert set(results[0].data) == ROW_KEYS
    assert {(j.config["method"], j.config["power"]) for j in jobs} == {("joint", None), ("jacobian", 0.5)}


def test_failed_job_is_recorded_and_not_reused(tmp_db):
    from taskexp.jobs.cached import run_cached

    db = Database(tmp_db)
    config = {"kind": "test", "x": 1}

    def boom():
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        run_cached(db, config, boom, seed=3)
    [failed] = db.jobs(kind="test")
    assert failed.status == "failed" and "boom" in failed.error
    rows, reused = run_cached(db, config, lambda: [("r", {"v": 1})], seed=3)
    assert (rows, reused) == ([("r", {"v": 1})], False)
    assert run_cached(db, config, lambda: [("r", {"v": 2})], seed=3) == ([("r", {"v": 1})], True)
    # The failed job's row is reused (a plain key has one job), now done and without the old error.
    assert [(j.id, j.status, j.error) for j in db.jobs(kind="test")] == [(failed.id, "done", None)]


@pytest.fixture
def filled_db(cli, tmp_db):
    code, _, err = cli("entropy", "--power", "-1..1", *SMALL, "--db", tmp_db)
    assert code == 0, err
    code, _, err = cli("entropy", "--nsr", "0,90", *SMALL, "--db", tmp_db)
    assert code == 0, err
    return tmp_db


@pytest.mark.parametrize("fmt,marker", [("markdown", "| env |"), ("latex", r"\begin{tabular}"),
                                        ("csv", "rms_action_norm"), ("terminal", "jacobian")])
def test_report_formats(cli, filled_db, fmt, marker, tmp_path):
    code, out, err = cli("report", "--table", "entropy", "--format", fmt, "--db", filled_db)
    assert code == 0, err
    assert marker in out
    assert "taas" in out and "joint" in out
    if fmt == "latex":
        assert r"\end{table}" in out and "±" not in out and "%" not in out.replace(r"\%", "")
    if fmt == "markdown":
        table = [line for line in out.splitlines() if line.startswith("|")]
        assert len(table) == 2 + 6 + 2  # header, rule, joint + 5 powers, 2 NSR rows
        assert len({line.count("|") for line in table}) == 1
    target = tmp_path / f"report.{fmt}"
    code, out_file, err = cli("report", "--format", fmt, "--db", filled_db, "--out", str(target))
    assert code == 0, err
    assert target.read_text() == out and out_file == ""


def test_report_filters_by_env(cli, filled_db):
    code, out, _ = cli("report", "--format", "csv", "--env", "planar-reach", "--db", filled_db)
    assert code == 0 and len(_csv_rows(out)) == 8
    assert_one_line_error(*cli("report", "--env", "tiago-reach", "--db", filled_db))


def _is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plots_write_png_files(cli, filled_db, tmp_path):
    code, out, err = cli("plot", "entropy", "--out", str(tmp_path / "x.png"), "--db", filled_db)
    assert code == 0, err
    assert _is_png(tmp_path / "x.png") and "wrote" in out
    code, out, err = cli("plot", "samples", "--out", str(tmp_path / "y.png"))
    assert code == 0, err
    assert _is_png(tmp_path / "y.png")
    code, _, err = cli("plot", "samples", "--q", "0,0.5,1,1.5", "--out", str(tmp_path / "figs" / "z.png"))
    assert code == 0, err
    assert _is_png(tmp_path / "figs" / "z.png")
    code, _, err = cli("plot", "nsr", "--out", str(tmp_path / "nsr.png"), "--db", filled_db)
    assert code == 0, err
    assert _is_png(tmp_path / "nsr.png")


def test_plot_errors(cli, filled_db, tmp_path):
    assert_one_line_error(*cli("plot", "norm", "--out", str(tmp_path / "n.png"), "--db", filled_db))
    assert_one_line_error(*cli("plot", "samples", "--q", "0,1", "--out", str(tmp_path / "q.png")), "--q")
    assert_one_line_error(*cli("plot", "entropy", "--out", str(tmp_path / "e.png"), "--db",
                               str(tmp_path / "missing.sqlite")), "no database")
    assert not any(tmp_path.glob("*.png"))


@pytest.mark.parametrize("argv", [[], ["--help"], ["entropy", "--help"], ["report", "--help"], ["plot"],
                                  ["plot", "--help"], ["plot", "entropy", "--help"], ["plot", "norm", "--help"],
                                  ["plot", "nsr", "--help"], ["plot", "samples", "--help"]])
def test_help_exits_zero(cli, argv):
    code, out, err = cli(*argv)
    assert code == 0, err
    assert "Usage" in out and "Traceback" not in out + err


def _all_command_paths():
    """Every command and sub-command of the ``taskexp`` app (so new commands are covered too)."""
    import typer

    from taskexp.cli.main import app

    def walk(command, path):
        yield path
        for name, sub in (getattr(command, "commands", None) or {}).items():
            yield from walk(sub, [*path, name])

    return list(walk(typer.main.get_command(app), []))


def test_every_command_has_help(cli):
    paths = _all_command_paths()
    assert ["entropy"] in paths and ["report"] in paths and ["plot", "samples"] in paths
    for path in paths:
        code, out, err = cli(*path, "--help")
        assert code == 0, (path, err)
        assert "Usage" in out and "Traceback" not in out + err, path


def test_cli_import_does_not_pull_heavy_dependencies(tmp_path):
    script = (
        "import sys\n"
        "from taskexp.cli.main import main\n"
        "try:\n"
        "    main(['entropy', '--help'])\n"
        "except SystemExit as exc:\n"
        "    assert exc.code == 0, exc.code\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'stable_baselines3', 'pybullet'))\n"
        "print('HEAVY', heavy)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "HEAVY []" in result.stdout, result.stdout[-500:]
