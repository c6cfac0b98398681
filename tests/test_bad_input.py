"""Bad input to every command: one line on stderr, exit status 2, no traceback, nothing stored (issue 7).

Each case runs twice: against a stored results database (a copy of a small template, which must stay
byte-identical, with no file added beside it) and with no database at all (none may be created). The
cases cover the defects D6–D10 and D12 of issue 7 (non-finite values, seeds, range sizes, long
database names, figure paths, empty options) for entropy, train, sweep, report, plot *, show and jobs.
Every case is refused while validating, before any measurement, training or rendering starts.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from claims_helpers import add_entropy, add_runs
from taskexp.storage import Database

LONG = "d" * 300  # D9: a file name over 255 bytes
HUGE = "99999999999999999999"  # D8: a seed beyond every integer type

#: ``(argv, fragment)``: the command and a part of its error message (with a stored database).
CASES = [
    # --- entropy -------------------------------------------------------------------------------------
    (["entropy", "--power", "1e308"], "--power"),  # D6
    (["entropy", "--nsr", "0", "--std", "inf"], "--std"),  # D6
    (["entropy", "--nsr", "0", "--std", "nan"], "--std"),  # D6
    (["entropy", "--nsr", "0", "--std", "1e200"], "--std"),  # n·σ² would overflow
    (["entropy", "--power", "0", "--norm", "inf"], "--norm"),
    (["entropy", "--power", "0", "--norm", "1e308"], "--norm"),
    (["entropy", "--seed", "-1"], "--seed"),  # D8
    (["entropy", "--seed", HUGE], "--seed"),  # D8
    (["entropy", "--power", "-1..2:0.00001"], "--power"),  # D7: more than 1,000 values
    (["entropy", "--nsr", "0..100:0.00001"], "--nsr"),  # D7
    (["entropy", "--power", "0..1:1e-320"], "--power"),  # D7: the number of steps overflows
    (["entropy", "--power", "0..1", "--step", "nan"], "--step"),  # D7
    (["entropy", "--power", ""], "--power"),  # D12: empty is an error, not the default
    (["entropy", "--power", "0", "--norm", ""], "--norm"),  # D12
    (["entropy", "--nsr", ""], "--nsr"),  # D12
    (["entropy", "--configs", HUGE], "--configs"),
    (["entropy", "--power", "0", "--configs", "5000000", "--samples", "3"], "--samples"),  # C·S beyond 10⁷
    (["entropy", "--power", "0", "--nsr", "0"], "either --power or --nsr"),
    (["entropy", "--db", LONG], "too long"),  # D9
    (["entropy", "--nsr", "0", "--std", "1e-300"], "--std"),  # round 3: n·σ² underflows; names --std, not --norm
    (["entropy", "--power", "0", "--samples", "2"], "--samples"),  # round 3: a singular fitted covariance
    (["entropy", "--db", ""], "--db"),  # round 3: empty is an error, not the default
    # --- train ---------------------------------------------------------------------------------------
    (["train", "--std", "inf"], "--std"),  # D6
    (["train", "--std", "nan"], "--std"),  # D6
    (["train", "--power", "nan"], "--power"),  # D6
    (["train", "--power", "inf"], "--power"),  # D6
    (["train", "--seed", "-1"], "--seed"),  # D8
    (["train", "--seed", HUGE], "--seed"),  # D8
    (["train", "--power", ""], "--power"),  # D12
    (["train", "--steps", "0"], "--steps"),
    (["train", "--method", "nope"], "nope"),
    (["train", "--db", LONG], "too long"),  # D9
    (["train", "--std", "1e308"], "--std"),  # round 3: beyond RunConfig's MAX_STD
    # --- sweep ---------------------------------------------------------------------------------------
    (["sweep", "--power", "nan"], "--power"),  # D6
    (["sweep", "--std", "inf"], "--std"),  # D6
    (["sweep", "--power", "-1..2:0.00001"], "--power"),  # D7
    (["sweep", "--nsr", "0..100:0.00001", "--dry-run"], "--nsr"),  # D7: refused, not a hang
    (["sweep", "--power", ""], "--power"),  # D12
    (["sweep", "--std", "", "--dry-run"], "--std"),  # D12
    (["sweep", "--seeds", "0"], "--seeds"),
    (["sweep", "--seeds", HUGE], "--seeds"),
    (["sweep", "--seeds", "2000", "--nsr", "0..90:10"], "--yes"),  # a grid beyond the cap of 5,000 runs
    (["sweep", "--db", LONG], "too long"),  # D9
    (["sweep", "--std", "1e200", "--nsr", "0", "--seeds", "1"], "--std"),  # round 3
    # --- report --------------------------------------------------------------------------------------
    (["report", "--table", "nope"], "table"),
    (["report", "--format", "xml"], "format"),
    (["report", "--table", "success", "--env", "planar-reach", "--power", "nan"], "--power"),  # D6
    (["report", "--table", "success", "--env", "planar-reach", "--power", "inf"], "--power"),  # D6
    (["report", "--table", "success", "--env", "planar-reach", "--steps", "0"], "--steps"),
    (["report", "--table", "success"], "--env"),
    (["report", "--db", LONG], "too long"),  # D9
    # --- plot ----------------------------------------------------------------------------------------
    (["plot", "entropy", "--out", "figure"], "--out"),  # D10: no extension
    (["plot", "entropy", "--out", "."], "--out"),  # D10: a directory
    (["plot", "entropy", "--out", "e.png", "--norm", "nan"], "--norm"),
    (["plot", "entropy", "--out", "e.png", "--db", LONG], "too long"),  # D9
    (["plot", "norm", "--out", "figures/"], "--out"),  # D10
    (["plot", "nsr", "--out", "figure"], "--out"),  # D10
    (["plot", "curves", "--out", "figure"], "--out"),  # D10
    (["plot", "curves", "--out", "c.png", "--std", ""], "--std"),  # D12: not "no filter"
    (["plot", "curves", "--out", "c.png", "--seeds", "-1"], "--seeds"),
    (["plot", "curves", "--out", "c.png", "--metric", "nope"], "--metric"),
    (["plot", "bias", "--out", "b.png", "--seed", "-1"], "--seed"),  # D8
    (["plot", "bias", "--out", "b.png", "--seed", HUGE], "--seed"),  # D8
    (["plot", "bias", "--out", "figure", "--seed", "0"], "--out"),  # D10
    (["plot", "profiles", "--out", "figure"], "--out"),  # D10
    (["plot", "samples", "--out", "s.png", "--norm", "nan"], "--norm"),  # D6
    (["plot", "samples", "--out", "s.png", "--norm", "inf"], "--norm"),  # D6
    (["plot", "samples", "--out", "s.png", "--seed", "-1"], "--seed"),  # D8
    (["plot", "samples", "--out", "s.png", "--seed", HUGE], "--seed"),  # D8
    (["plot", "samples", "--out", "figure"], "--out"),  # D10
    (["plot", "samples", "--out", "."], "--out"),  # D10
    (["plot", "samples", "--out", "s.png", "--q", ""], "--q"),  # D12
    (["plot", "samples", "--out", "s.png", "--q", "0,1"], "--q"),
    (["plot", "samples", "--out", "s.png", "--samples", HUGE], "--samples"),
    (["plot", "samples", "--out", "s.png", "--env", "tiago-reach"], "planar"),
    (["plot", "traces", "--out", "t.png", "--std", "nan"], "--std"),  # D6
    (["plot", "traces", "--out", "t.png", "--std", "inf"], "--std"),  # D6
    (["plot", "traces", "--out", "t.png", "--seed", "-1"], "--seed"),  # D8
    (["plot", "traces", "--out", "t.png", "--seed", HUGE], "--seed"),  # D8
    (["plot", "traces", "--out", "figure"], "--out"),  # D10
    (["plot", "traces", "--out", "."], "--out"),  # D10
    (["plot", "traces", "--out", "t.png", "--nsr", ""], "--nsr"),  # D12
    (["plot", "traces", "--out", "t.png", "--nsr", "0,101"], "--nsr"),
    (["plot", "traces", "--out", "t.png", "--steps", HUGE], "--steps"),
    # --- show ----------------------------------------------------------------------------------------
    (["show", "--out", "x.png", "--seed", "-1"], "--seed"),  # D8
    (["show", "--out", "x.png", "--seed", HUGE], "--seed"),  # D8
    (["show", "--out", "x.jpg"], "--out"),
    (["show", "--out", "scene.png/"], "--out"),  # D10
    (["show", "--out", "x.png", "--steps", "0"], "--steps"),
    (["show", "--out", "x.png", "--width", "1"], "--width"),
    (["show", "--out", "x.png", "--policy", "model.zip"], "--policy"),
    (["show", "--out", "x.png", "--bias-init", ""], "--bias-init"),  # D12
    (["show", "--out", "x.png", "--env", "planar-reach"], "no 3-D scene"),
    # --- jobs ----------------------------------------------------------------------------------------
    (["jobs", "--db", LONG], "too long"),  # D9
    (["jobs", "--db", "missing.sqlite"], "no database"),
    (["jobs", "--no-such-option"], "no-such-option"),
    (["jobs", "--kind", "nope"], "--kind"),  # round 3
]


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A small schema-2 results database: 3 TAAS runs and two entropy rows of planar-reach."""
    path = tmp_path_factory.mktemp("template") / "results.sqlite"
    db = Database(str(path))
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=[40.0, 50.0, 60.0],
             curves=[([0, 1000], [1.0, 2.0])] * 3)
    add_entropy(db, "planar-reach", "joint", 0.5, -3.0, 0.1, norm_scaling=None)
    add_entropy(db, "planar-reach", "jacobian", 0.5, -2.5, 0.1, power=0.0)
    db.engine.dispose()
    return path


def _files(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


def _case_id(case) -> str:
    argv, _ = case
    return " ".join(arg if len(arg) < 40 else arg[:8] + "..." for arg in argv).replace(" ", "_") or "empty"


@pytest.mark.parametrize("stored", [True, False], ids=["stored-db", "no-db"])
@pytest.mark.parametrize("case", CASES, ids=[_case_id(case) for case in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(cli, template, tmp_path, monkeypatch, case, stored):
    argv, fragment = case
    folder = tmp_path / "db"
    folder.mkdir()
    database = folder / "results.sqlite"
    if stored:
        shutil.copyfile(template, database)
    monkeypatch.setenv("TASKEXP_DB", str(database))
    before = _files(tmp_path)

    code, out, err = cli(*argv)

    lines = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err and out == "", (out, err)
    if stored or "no database" not in err:  # without a database, commands that read one may say so first
        assert fragment in lines[0], lines[0]
    assert _files(tmp_path) == before  # the database byte-identical (or still absent), no figure, no new file
