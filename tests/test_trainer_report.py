"""The trainer-equivalence report (``report --table trainers``) and its curve figure, on hand-made databases."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.stats

from claims_helpers import add_runs, spread, successes
from taskexp.reporting.comparison import TRAINERS, comparison_report, comparison_selections
from taskexp.storage import Database

ENV = "planar-reach"


@pytest.fixture
def two_trainer_dbs(tmp_path):
    """sb3 runs in one database, batched runs in another (as the reproduction stores them)."""
    reference, tested = Database(str(tmp_path / "sb3.sqlite")), Database(str(tmp_path / "batched.sqlite"))
    curve = [(np.arange(0, 9000, 3000), np.array([0.0, 40.0, 80.0]))] * 8
    # Same distribution: equivalent.  PPO Std 1.0: far apart in performance.  TAAS Std 0.3: 3 seeds only.
    add_runs(reference, ENV, "taas", 1.0, 50.0, performance=spread(90.0, 8, 2.0), success=successes(7, 8),
             norm=spread(0.9, 8, 0.05), curves=curve)
    add_runs(tested, ENV, "taas", 1.0, 50.0, performance=spread(90.5, 8, 2.0), success=successes(8, 8),
             norm=spread(0.9, 8, 0.05), curves=curve, trainer="batched")
    add_runs(reference, ENV, "ppo", 1.0, None, performance=spread(90.0, 6, 1.0), curves=curve[:6])
    add_runs(tested, ENV, "ppo", 1.0, None, performance=spread(60.0, 6, 1.0), curves=curve[:6], trainer="batched")
    add_runs(reference, ENV, "taas", 0.3, 0.0, performance=spread(60.0, 3, 5.0))
    add_runs(tested, ENV, "taas", 0.3, 0.0, performance=spread(60.0, 3, 5.0), trainer="batched")
    add_runs(tested, ENV, "taas", 0.5, 0.0, performance=spread(60.0, 6, 5.0), trainer="batched")  # one trainer only
    return [reference, tested]


def _records(report) -> dict[tuple, dict]:
    return {(r["method"], r["std"], r["table"]): r for r in report.records}


def test_verdicts_per_cell_and_metric_with_the_right_tests(two_trainer_dbs):
    report = comparison_report(TRAINERS, two_trainer_dbs, ENV)
    records = _records(report)
    assert {key[:2] for key in records} == {("taas", 1.0), ("ppo", 1.0), ("taas", 0.3)}  # 0.5: batched only
    same = records[("taas", 1.0, "trainers:performance")]
    assert same["verdict"] == "equivalent" and same["statistic"] == "welch_t"
    expected = scipy.stats.ttest_ind(spread(90.5, 8, 2.0), spread(90.0, 8, 2.0), equal_var=False).pvalue
    assert same["p_value"] == pytest.approx(expected, rel=1e-9)
    assert same["ours"]["n"] == 8 and same["reference"]["trainer"] == "sb3"
    success = records[("taas", 1.0, "trainers:success")]
    assert success["statistic"] == "boschloo"
    assert success["p_value"] == pytest.approx(scipy.stats.boschloo_exact([[7, 8], [1, 0]]).pvalue, rel=1e-6)
    assert records[("ppo", 1.0, "trainers:performance")]["verdict"] == "differs"
    interval = scipy.stats.ttest_ind(spread(60.0, 6, 1.0), spread(90.0, 6, 1.0), equal_var=False).confidence_interval()
    assert records[("ppo", 1.0, "trainers:performance")]["difference"] == pytest.approx(
        {"estimate": -30.0, "low": interval.low, "high": interval.high})
    assert success["difference"]["estimate"] == pytest.approx(1 / 8)  # 8/8 batched − 7/8 sb3
    assert success["difference"]["low"] < 0 < success["difference"]["high"]
    assert records[("taas", 0.3, "trainers:performance")]["difference"] is not None  # 3 runs: an interval, no verdict
    assert records[("taas", 0.3, "trainers:performance")]["verdict"] == "not judged"
    # PPO performance differs; success 7/8 vs 8/8 and 6/6 vs 6/6 cannot be shown within ± 10 pp: undecided
    assert report.notes[0].startswith("3 of 6 comparisons show the trainers equivalent within the margin")
    assert success["verdict"] == "undecided" and "1 differ, 2 undecided" in report.notes[0]
    assert "(3 not judged" in report.notes[0]  # TAAS Std 0.3: three seeds
    json.dumps(report.records)  # JSON-ready
    row = report.frame[(report.frame["cell"] == "PPO, Std 1") & (report.frame["metric"] == "performance")].iloc[0]
    assert row["batched − sb3 (95 % CI)"].startswith("-30.0 (")


def test_cli_reads_several_databases_and_draws_the_curves(cli, two_trainer_dbs, tmp_path):
    dbs = [arg for db in two_trainer_dbs for arg in ("--db", db.url)]
    code, out, err = cli("report", "--table", "trainers", "--env", ENV, "--format", "json", *dbs)
    assert code == 0, err
    assert len(json.loads(out)) == 9
    out_file = tmp_path / "trainers.png"
    code, _, err = cli("plot", "trainers", "--env", ENV, "--metric", "mean_return", "--out", out_file, *dbs)
    assert code == 0 and out_file.stat().st_size > 0, err
    code, _, err = cli("report", "--table", "success", "--env", ENV, *dbs)
    assert code == 2 and "read several databases" in err


def test_curves_come_only_from_each_runs_own_database(two_trainer_dbs):
    """Job ids are per database: the sb3 runs' curves must not be looked up in the batched database."""
    from taskexp.reporting.runs import selection_curves

    reference_db, tested_db = two_trainer_dbs
    pairing = comparison_selections(TRAINERS, two_trainer_dbs, ENV)
    reference, tested = pairing.reference, pairing.tested
    assert selection_curves(tested_db, reference, "train_curve").empty  # the same job ids exist there
    assert selection_curves(reference_db, tested, "train_curve").empty
    own = selection_curves(reference_db, reference, "train_curve")
    assert len(own) > 0 and set(own["job_id"]) <= set(reference.runs["job_id"])
