"""Per-cell verdicts against the thesis, the JSON records of every report, run groups (one
configuration per cell), IQM cells, the improvement table and performance profiles."""

from __future__ import annotations

import json
import re
import math

import numpy as np
import pytest
import scipy.stats

from claims_helpers import add_entropy, add_runs, spread, successes
from taskexp.reporting.verdicts import judge_mean, judge_success, summary_line
from taskexp.stats import iqm_with_ci, probability_of_improvement
from taskexp.storage import Database

RECORD_KEYS = {"table", "env", "method", "std", "nsr", "ours", "thesis", "statistic", "p_value", "verdict"}
VERDICT_KEYS = {"margin", "difference", "difference_ci90_low", "difference_ci90_high", "tost_p_value",
                "detectable_difference"}
T24 = scipy.stats.t.ppf(0.975, 24)


def thesis_like(mean: float, half_width: float, n: int = 25) -> np.ndarray:
    """A sample with exactly the thesis' mean and the sd its half-width implies."""
    return spread(mean, n, half_width * math.sqrt(25) / T24)


# --- verdicts on known cases ------------------------------------------------------------------------


def test_identical_samples_agree_only_where_equivalence_is_shown():
    verdict = judge_mean(thesis_like(1.06, 0.03), 1.06, 0.03, margin=0.106)  # Table A.3, Std 1.0 / NSR 0 %
    assert verdict.verdict == "agree" and verdict.statistic == "welch_t"
    assert verdict.p_value == pytest.approx(1.0) and verdict.equivalence.p_value < 0.05
    # The same means with the spread of Table A.1, Std 1.0 / NSR 0 % (82.8 ± 10.4): 25 runs cannot show
    # equivalence within ± 9.03 (10 % of 90.3), so the cell is undecided, not "agrees".
    wide = judge_mean(thesis_like(82.8, 10.4), 82.8, 10.4, margin=9.03)
    assert wide.verdict == "undecided" and wide.p_value == pytest.approx(1.0) and wide.equivalence.p_value > 0.05


def test_far_apart_samples_disagree():
    verdict = judge_mean(spread(40.0, 10, 5.0), 82.8, 10.4, margin=9.03)
    assert verdict.verdict == "differ" and verdict.p_value < 1e-6
    # The p-value is Welch's test with the reconstructed sd (10.4·5 / t₀.₉₇₅,₂₄).
    reference = scipy.stats.ttest_ind_from_stats(40.0, 5.0, 10, 82.8, 10.4 * 5 / T24, 25, equal_var=False)
    assert verdict.p_value == pytest.approx(reference.pvalue, rel=1e-9)


def test_small_samples_are_not_judged():
    for values in (spread(82.8, 4, 10.0), np.array([]), np.array([1.0])):
        verdict = judge_mean(values, 82.8, 10.4, margin=9.03)
        assert (verdict.verdict, verdict.p_value, verdict.statistic) == ("not judged", None, None)
    assert judge_success(successes(4, 4), 0.92).verdict == "not judged"


def test_success_verdicts_are_exact_tests_of_proportions():
    undecided = judge_success(successes(9, 10), 0.92)  # 9/10 vs 23/25: no difference found, none excluded
    assert undecided.verdict == "undecided" and undecided.statistic == "boschloo"
    assert undecided.p_value == pytest.approx(scipy.stats.boschloo_exact([[9, 23], [1, 2]]).pvalue)
    disagree = judge_success(successes(2, 10), 0.92)  # 2/10 vs 23/25
    assert disagree.verdict == "differ" and disagree.p_value < 0.001
    assert judge_success(successes(10, 10), 1.0).p_value == 1.0  # 10/10 vs 25/25


def test_summary_line():
    verdicts = [judge_mean(thesis_like(1.0, 0.1), 1.0, 0.1, 0.2), judge_mean(spread(5.0, 6, 0.1), 1.0, 0.1, 0.2),
                judge_mean(spread(1.0, 3, 0.1), 1.0, 0.1, 0.2)]
    assert summary_line(verdicts) == ("1 of 2 cells agree (equivalent within the margin, TOST at α = 0.05), 1 differ, "
                                      "0 undecided (1 cell with fewer than 5 seeds of ours not judged)")
    assert summary_line(verdicts[:2], missing_thesis_cells=1).endswith(
        "(0 cells with fewer than 5 seeds of ours not judged); the thesis has 1 more cell of this table that we "
        "have no runs for")


# --- reports on a small database ------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid_db(tmp_path_factory):
    """Planar runs: Std 1.0 × NSR 0/50 (6 seeds each; NSR 50 far below the thesis), Std 0.3 × NSR 0 (3 seeds),
    PPO at Std 1.0 (6 seeds). Built once; tests only read it (one adds an entropy row)."""
    db = Database(str(tmp_path_factory.mktemp("grid") / "grid.sqlite"))
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=spread(82.8, 6, 10.0), success=successes(6, 6),
             norm=spread(1.06, 6, 0.03))
    add_runs(db, "planar-reach", "taas", 1.0, 50.0, performance=spread(40.0, 6, 3.0), success=successes(2, 6),
             norm=spread(1.01, 6, 0.05))
    add_runs(db, "planar-reach", "taas", 0.3, 0.0, performance=spread(54.7, 3, 5.0), success=successes(2, 3))
    add_runs(db, "planar-reach", "ppo", 1.0, None, performance=spread(80.0, 6, 5.0), success=successes(6, 6))
    return db.url


def cells(text: str) -> list[list[str]]:
    """Markdown table cells, without the hover titles (``<span title="...">...</span>``) of verdict cells."""
    text = re.sub(r'<span title="[^"]*">(.*?)</span>', r"\1", text)
    return [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines() if line.startswith("|")]


def test_compare_thesis_marks_every_cell_and_summarises(cli, grid_db):
    code, out, err = cli("report", "--table", "performance", "--env", "planar-reach", "--compare", "thesis",
                         "--format", "markdown", "--db", grid_db)
    assert code == 0, err
    header, _, std1, std03 = cells(out)
    assert header == ["Std / NSR", "0 %", "0 % thesis", "50 %", "50 % thesis", "PPO"]  # registry-agnostic columns
    assert std1[2] == "82.8 (± 10.4) ?" and std1[4] == "90.3 (± 1.5) ✗"  # 6 seeds cannot show ± 9.03
    assert std1[5].startswith("80.0") and std03[5] == "–"
    assert std03[2] == "54.7 (± 17.3) ·"  # three seeds: not judged
    assert ("0 of 2 cells agree (equivalent within the margin, TOST at α = 0.05), 1 differ, 1 undecided (2 cells "
            "with fewer than 5 seeds of ours not judged)") in out
    assert 'title="undecided: ours − thesis = ' in out  # the verdict cell's hover text: difference, margin, ...
    assert "the thesis has 31 more cells" in out  # 35 cells in Table A.1, 4 shown


def test_json_records_have_the_documented_fields(cli, grid_db):
    code, out, err = cli("report", "--table", "success", "--env", "planar-reach", "--compare", "thesis",
                         "--format", "json", "--db", grid_db)
    assert code == 0, err
    records = json.loads(out)
    assert all(set(r) == RECORD_KEYS | VERDICT_KEYS for r in records)
    by_cell = {(r["method"], r["std"], r["nsr"]): r for r in records}
    cell = by_cell[("taas", 1.0, 50.0)]
    assert cell["ours"] == {"mean": pytest.approx(2 / 6), "ci95": None, "n": 6}  # success as a fraction
    assert cell["thesis"] == {"mean": 1.0, "ci95": None, "n": 25}
    assert cell["statistic"] == "boschloo" and cell["verdict"] == "differ" and cell["p_value"] < 0.05
    assert cell["margin"] == 0.1 and cell["difference"] == pytest.approx(2 / 6 - 1)
    assert by_cell[("taas", 0.3, 0.0)]["verdict"] == "not judged"
    assert by_cell[("ppo", 1.0, None)]["thesis"] is None  # the thesis tabulates TAAS only
    assert by_cell[("taas", 0.3, 50.0)]["ours"]["n"] == 0  # a thesis cell we have no runs for, inside our grid
    assert "cells agree" in err  # the summary goes to standard error with JSON
    code, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "json", "--db", grid_db)
    perf = {(r["method"], r["std"], r["nsr"]): r for r in json.loads(out)}[("taas", 1.0, 0.0)]
    values = spread(82.8, 6, 10.0)
    assert perf["ours"]["mean"] == pytest.approx(values.mean())
    assert perf["ours"]["ci95"] == pytest.approx(scipy.stats.t.ppf(0.975, 5) * 10.0 / math.sqrt(6))
    assert perf["thesis"] is None and perf["verdict"] == "not judged"  # no --compare


def test_csv_carries_numbers_in_their_own_columns(cli, grid_db):
    import io

    import pandas as pd

    code, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--compare", "thesis",
                       "--format", "csv", "--db", grid_db)
    assert code == 0
    frame = pd.read_csv(io.StringIO(out))
    assert list(frame.columns[:8]) == ["table", "env", "method", "std", "nsr", "value", "ci95", "n"]
    row = frame[(frame["method"] == "taas") & (frame["std"] == 1.0) & (frame["nsr"] == 0.0)].iloc[0]
    assert row["value"] == pytest.approx(82.8) and row["n"] == 6 and row["thesis_value"] == 82.8
    assert row["p_value"] == pytest.approx(1.0) and row["verdict"] == "undecided"
    assert row["margin"] == pytest.approx(9.03) and row["detectable_difference"] > 9.03
    for column in ("value", "ci95", "n", "p_value", "tost_p_value", "margin"):
        assert pd.api.types.is_numeric_dtype(frame[column]), column  # numbers, not display strings


def test_entropy_report_json(cli, tmp_path):
    db = Database(str(tmp_path / "e.sqlite"))
    add_entropy(db, "planar-reach", "joint", 0.5, -3.0, 0.05, norm_scaling=None)
    add_entropy(db, "planar-reach", "jacobian", 0.5, -3.1, 0.01, power=-1.0)
    add_entropy(db, "planar-reach", "jacobian", 0.5, -2.9, 0.05, power=-1.0, norm_scaling=None)  # an old row
    code, out, _ = cli("report", "--format", "json", "--db", db.url)
    assert code == 0
    records = json.loads(out)
    assert all(set(r) >= RECORD_KEYS for r in records)
    assert [(r["method"], r["power"], r["norm_scaling"], r["ours"]["mean"]) for r in records] == [
        ("joint", None, None, -3.0), ("jacobian", -1.0, "mean", -3.1), ("jacobian", -1.0, "per-config", -2.9)]
    assert records[1]["ours"] == {"mean": -3.1, "ci95": 0.01, "n": 100}


@pytest.mark.parametrize("table", ["entropy", "success", "performance", "action-norm", "improvement", "claims"])
def test_every_report_has_json(cli, grid_db, table):
    extra = ["--a", "taas:nsr=0", "--b", "ppo"] if table == "improvement" else []
    if table == "entropy":
        add_entropy(Database(grid_db), "planar-reach", "joint", 0.5, -3.0, 0.05, norm_scaling=None)
    code, out, err = cli("report", "--table", table, "--env", "planar-reach", "--format", "json", *extra,
                         "--db", grid_db)
    assert code == 0, err
    records = json.loads(out)
    assert isinstance(records, list) and records
    assert all(isinstance(r, dict) for r in records)


# --- one configuration per cell (issue 7, D5) ----------------------------------------------------


def test_cells_pool_only_runs_of_one_configuration(cli, tmp_path):
    """A cell with 3 seeds at 2,000 steps, one more run of another power and two of fewer steps:
    the report shows the 3-seed group and says so; --steps and --power choose the others."""
    db = Database(str(tmp_path / "d5.sqlite"))
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=[10.0, 20.0, 30.0], steps=2000)
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=[90.0], steps=2000, power=1.0, first_seed=1)
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=[70.0, 80.0], steps=1000)
    code, out, err = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "markdown",
                         "--db", db.url)
    assert code == 0, err
    assert cells(out)[2][1].startswith("20.0") and cells(out)[2][1].endswith("[3]")
    assert "3 run groups; shown power=0.0, steps=2000 [3 seeds]" in out
    assert "power=1.0, steps=2000 [1 seeds]" in out and "power=0.0, steps=1000 [2 seeds]" in out
    _, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "markdown",
                    "--steps", "1000", "--db", db.url)
    assert cells(out)[2][1] == "75.0 (± 63.5) [2]" and "run groups" not in out
    _, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "markdown",
                    "--power", "1", "--db", db.url)
    assert cells(out)[2][1] == "90.0 [1]"
    code, _, err = cli("report", "--table", "performance", "--env", "planar-reach", "--steps", "5", "--db", db.url)
    assert code == 2 and "match --steps" in err


def test_schema_1_curve_points_and_schema_2_curve_arrays_read_alike(tmp_path):
    from taskexp.reporting.runs import curve_points, load_selection, selection_curves

    db = Database(str(tmp_path / "curves.sqlite"))
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=[1.0],
             curves=[([0.0, 500.0, 1000.0], [0.0, 5.0, 10.0])])  # one train_curve row of arrays
    job = db.jobs()[0]
    old = [("curve", {"step": s, "mode": "stochastic", "mean_return": r, "performance": r / 2})
           for s, r in ((0, 0.0), (500, 4.0))]
    new = [("curve", {"step": [0, 500], "mean_return": [0.0, 4.0], "performance": [0.0, 2.0], "episodes": 10})]
    from claims_helpers import train_config
    for rows, seed in ((old, 7), (new, 8)):
        db.finish_job(db.start_job(train_config("planar-reach", "taas", 0.3, 0.0, seed), seed), [
            ("eval", {"mode": "stochastic", "episodes": 1, "mean_return": 0, "performance": 0, "success": False,
                      "rms_action_norm": 1.0}), *rows])
    points = curve_points(db, "curve")
    by_seed = {seed: frame[["step", "mean_return", "performance"]].to_numpy().tolist()
               for seed, frame in points.merge(
                   load_selection(db, "planar-reach").runs[["job_id", "seed"]], on="job_id").groupby("seed")}
    assert by_seed[7] == by_seed[8] == [[0.0, 0.0, 0.0], [500.0, 4.0, 2.0]]
    train = selection_curves(db, load_selection(db, "planar-reach"), "train_curve")
    assert train[train.job_id == job.id]["performance"].tolist() == [0.0, 5.0, 10.0]


# --- aggregates --------------------------------------------------------------------------------


def test_iqm_cells(cli, grid_db):
    code, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--stat", "iqm",
                       "--format", "json", "--db", grid_db)
    assert code == 0
    record = {(r["method"], r["std"], r["nsr"]): r for r in json.loads(out)}[("taas", 1.0, 50.0)]
    iqm, low, _high = iqm_with_ci([spread(40.0, 6, 3.0)])
    assert record["ours"]["iqm"] == pytest.approx(iqm) and record["ours"]["iqm_low"] == pytest.approx(low)
    assert record["ours"]["mean"] == pytest.approx(40.0)  # "mean" stays the mean
    for argv in (["--table", "success", "--stat", "iqm"], ["--table", "performance", "--stat", "iqm", "--compare",
                                                           "thesis"], ["--table", "performance", "--stat", "median"]):
        code, _, err = cli("report", *argv, "--env", "planar-reach", "--db", grid_db)
        assert code == 2 and err.startswith("error:") and len(err.splitlines()) == 1, argv


def test_improvement_table(cli, grid_db):
    code, out, err = cli("report", "--table", "improvement", "--env", "planar-reach", "--a", "taas:nsr=0", "--b", "ppo",
                         "--format", "json", "--db", grid_db)
    assert code == 0, err
    (record,) = json.loads(out)  # one Std in common
    probability, low, high = probability_of_improvement([spread(82.8, 6, 10.0)], [spread(80.0, 6, 5.0)])
    assert record["std"] == 1.0 and record["method"] == "taas:nsr=0" and record["b"] == "ppo"
    assert record["ours"]["mean"] == pytest.approx(probability)
    assert (record["ours"]["low"], record["ours"]["high"]) == pytest.approx((low, high))
    for argv, message in ((["--a", "taas", "--b", "ppo"], "names 2 cells"), (["--a", "rrl", "--b", "ppo"], "no runs"),
                          (["--a", "taas:nsr=x", "--b", "ppo"], "malformed"), (["--a", "taas:nsr=0"], "--b")):
        code, _, err = cli("report", "--table", "improvement", "--env", "planar-reach", *argv, "--db", grid_db)
        assert code == 2 and message in err, (argv, err)


def test_plot_profiles(cli, grid_db):
    code, _out, err = cli("plot", "profiles", "--env", "planar-reach", "--out", "profiles.png", "--db", grid_db)
    assert code == 0, err
    with open("profiles.png", "rb") as handle:
        assert handle.read(8) == b"\x89PNG\r\n\x1a\n"
    from taskexp.reporting.aggregates import profile_curves
    from taskexp.reporting.runs import load_selection

    thresholds, curves = profile_curves(load_selection(Database(grid_db, create=False), "planar-reach"))
    profile, low, high, runs = curves["TAAS, NSR 0 %"]
    assert runs == 9 and thresholds[0] == 0.0
    # Two tasks (Std 1.0 and 0.3), each weighted equally: at τ = 0 every run is above.
    assert profile[0] == 1.0 and np.all(low <= profile + 1e-12) and np.all(profile <= high + 1e-12)


def test_shelf_tables_have_one_row_per_method(cli, tmp_path):
    """No Std grid in the thesis for the shelf: one row per method (and bias initialisation)."""
    db = Database(str(tmp_path / "shelf.sqlite"))
    add_runs(db, "tiago-shelf", "ppo", 1.0, None, performance=spread(10.0, 5, 1.0))
    add_runs(db, "tiago-shelf", "tsb", 1.0, None, performance=spread(150.0, 5, 1.0), bias_init="well-informed")
    add_runs(db, "tiago-shelf", "tsb", 1.0, None, performance=spread(140.0, 3, 1.0), bias_init="shifted")
    code, out, err = cli("report", "--table", "performance", "--env", "tiago-shelf", "--compare", "thesis",
                         "--format", "markdown", "--db", db.url)
    assert code == 0, err
    header, _, *rows = cells(out)
    assert header == ["method", "Std", "average performance"]
    assert [row[0] for row in rows] == ["PPO", "TSB (well-informed)", "TSB (shifted)"]  # the thesis' order
    assert rows[1][2] == "150.0 (± 1.2) [5]"
    assert "no performance table for tiago-shelf" in out
    _, out, _ = cli("report", "--table", "success", "--env", "tiago-shelf", "--format", "json", "--db", db.url)
    assert {r["method"] for r in json.loads(out)} == {"ppo", "tsb:bias_init=well-informed", "tsb:bias_init=shifted"}
