"""The simulator comparison (``report --table physics``, ``plot physics``; issue 17) on a hand-made database:
MuJoCo − PyBullet per cell, by the same comparison as the trainers table (``taskexp.reporting.comparison``)."""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any

import numpy as np
import pytest
import scipy.stats

from claims_helpers import add_runs, spread, successes
from taskexp.reporting.comparison import PHYSICS, comparison_report
from taskexp.reporting.render import render_report
from taskexp.reporting.verdicts import margin
from taskexp.stats import boschloo, newcombe_difference_ci95, welch, welch_difference_ci95, welch_equivalence
from taskexp.storage import Database

ENV = "tiago-reach-v1"
N = 6
CURVE: list[Any] = [(np.arange(0, 9000, 3000), np.array([0.0, 30.0, 60.0]))] * N
# (method, std, nsr) -> per engine: performance, successes of N, action norms
TAAS = ("taas", 1.0, 50.0)
PPO = ("ppo", 0.3, None)
SAMPLES: dict[tuple, dict[str | None, tuple[Any, int, Any]]] = {
    TAAS: {None: (spread(70.0, N, 2.0), 5, spread(0.90, N, 0.02)),
           "mujoco": (spread(70.5, N, 2.0), 6, spread(0.91, N, 0.02))},
    PPO: {None: (spread(70.0, N, 1.0), 6, spread(0.50, N, 0.02)),
          "mujoco": (spread(50.0, N, 1.0), 1, spread(0.70, N, 0.02))},
}


def _store(db: Database, physics: str | None, cells=(TAAS, PPO)) -> None:
    for cell in cells:
        performance, won, norm = SAMPLES[cell][physics]
        add_runs(db, ENV, *cell, performance=performance, success=successes(won, N), norm=norm, curves=CURVE,
                 physics=physics)


@pytest.fixture
def engines_db(tmp_path):
    """Both engines' runs in one database, plus a MuJoCo-only cell (not paired) and a PyBullet batched group."""
    db = Database(str(tmp_path / "engines.sqlite"))
    _store(db, None)
    _store(db, "mujoco")
    add_runs(db, ENV, "taas", 0.5, 0.0, performance=spread(60.0, N, 5.0), physics="mujoco")  # MuJoCo only
    add_runs(db, ENV, *TAAS, performance=spread(10.0, 3, 1.0), trainer="batched")  # fewer seeds: not shown
    return db


def _records(report) -> dict[tuple, dict]:
    return {(r["method"], r["table"].split(":")[1]): r for r in report.records}


def _wilson(k: int, n: int) -> tuple[float, float]:
    z = scipy.stats.norm.ppf(0.975)
    p = k / n
    centre, half = (p + z * z / (2 * n)) / (1 + z * z / n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) \
        / (1 + z * z / n)
    return centre - half, centre + half


def test_numbers_are_the_welch_and_newcombe_values(engines_db):
    report = comparison_report(PHYSICS, [engines_db], ENV)
    records = _records(report)
    assert {r["table"] for r in report.records} == {"physics:success", "physics:performance", "physics:action-norm"}
    assert {key[0] for key in records} == {"taas", "ppo"}  # TAAS Std 0.5 has MuJoCo runs only
    assert list(report.frame["cell"].unique()) == ["PPO, Std 0.3", "TAAS, Std 1, NSR 50 %"]  # no "[mujoco]"
    for cell in (TAAS, PPO):
        (a_perf, a_won, a_norm), (b_perf, b_won, b_norm) = SAMPLES[cell][None], SAMPLES[cell]["mujoco"]
        for metric, a, b in (("performance", a_perf, b_perf), ("action-norm", a_norm, b_norm)):
            record = records[(cell[0], metric)]
            t = scipy.stats.ttest_ind(b, a, equal_var=False)
            assert record["p_value"] == pytest.approx(t.pvalue, rel=1e-9)
            assert record["p_value"] == pytest.approx(welch(a, b).p_value, rel=1e-9)
            interval = t.confidence_interval()
            assert record["difference"] == pytest.approx(
                {"estimate": b.mean() - a.mean(), "low": interval.low, "high": interval.high}, rel=1e-9)
            expected = welch_difference_ci95(a, b)
            assert (record["difference"]["low"], record["difference"]["high"]) == pytest.approx(
                (expected.low, expected.high))
            assert record["ours"]["n"] == N and record["reference"] == {
                "physics": "pybullet", "mean": pytest.approx(a.mean()), "ci95": pytest.approx(
                    scipy.stats.t.ppf(0.975, N - 1) * a.std(ddof=1) / math.sqrt(N)), "n": N}
        record = records[(cell[0], "success")]
        assert record["statistic"] == "boschloo"
        assert record["p_value"] == pytest.approx(boschloo(a_won, N, b_won, N).p_value, rel=1e-9)
        assert record["p_value"] == pytest.approx(
            scipy.stats.boschloo_exact([[b_won, a_won], [N - b_won, N - a_won]]).pvalue, rel=1e-6)
        # Newcombe's hybrid score interval, by hand from the Wilson intervals
        pa, pb = a_won / N, b_won / N
        (la, ua), (lb, ub) = _wilson(a_won, N), _wilson(b_won, N)
        d = pb - pa
        hand = {"estimate": d, "low": d - math.hypot(pb - lb, ua - pa), "high": d + math.hypot(ub - pb, pa - la)}
        assert record["difference"] == pytest.approx(hand, rel=1e-9, abs=1e-12)
        assert record["difference"] == pytest.approx(vars(newcombe_difference_ci95(a_won, N, b_won, N)))
    assert any(note.startswith("TAAS, Std 1, NSR 50 %: 2 run groups; shown trainer=sb3") for note in report.notes)
    bound = margin("performance", ENV, 70.0)
    assert records[("taas", "performance")]["margin"] == pytest.approx(bound) == pytest.approx(7.7)
    a, b = SAMPLES[TAAS][None][0], SAMPLES[TAAS]["mujoco"][0]
    tost = welch_equivalence(a.mean(), a.std(ddof=1), N, b.mean(), b.std(ddof=1), N, bound)
    assert records[("taas", "performance")]["tost_p_value"] == pytest.approx(tost.p_value)


def test_verdicts(engines_db):
    records = _records(comparison_report(PHYSICS, [engines_db], ENV))
    verdicts = {key: record["verdict"] for key, record in records.items()}
    assert verdicts == {("taas", "performance"): "equivalent", ("taas", "action-norm"): "equivalent",
                        ("taas", "success"): "undecided",  # 5/6 vs 6/6: six seeds cannot show ± 10 pp
                        ("ppo", "performance"): "differs", ("ppo", "action-norm"): "differs",
                        ("ppo", "success"): "differs"}  # 6/6 vs 1/6


def test_too_few_runs_are_not_judged(tmp_path):
    db = Database(str(tmp_path / "few.sqlite"))
    add_runs(db, ENV, "ppo", 1.0, None, performance=spread(70.0, 3, 1.0))
    add_runs(db, ENV, "ppo", 1.0, None, performance=spread(70.0, 8, 1.0), physics="mujoco")
    report = comparison_report(PHYSICS, [db], ENV)
    assert {r["verdict"] for r in report.records} == {"not judged"}
    assert report.notes[0].startswith("0 of 0 comparisons show the engines equivalent")
    assert "(3 not judged: fewer than 5 runs of an engine)" in report.notes[0]


def test_formats(cli, engines_db):
    def run(fmt: str) -> str:
        code, out, err = cli("report", "--table", "physics", "--env", ENV, "--format", fmt, "--db", engines_db.url)
        assert code == 0, err
        return out

    markdown = run("markdown")
    assert "| cell | metric | pybullet | mujoco | mujoco − pybullet (95 % CI) | p-value |  |" in markdown
    assert "mujoco engine against the pybullet reference" in markdown
    assert "comparisons show the engines equivalent" in markdown and "action norm ± 10 % of pybullet's mean" in markdown
    ppo = next(line for line in markdown.splitlines() if line.startswith("| PPO, Std 0.3 | performance"))
    assert "-20.0 (" in ppo and ppo.endswith("| ✗ |")
    records = json.loads(run("json"))
    assert len(records) == 6 and {r["reference"]["physics"] for r in records} == {"pybullet"}
    rows = list(csv.DictReader(io.StringIO(run("csv"))))
    assert len(rows) == 6 and {"pybullet_mean", "mujoco_mean", "difference_low", "verdict"} <= set(rows[0])
    row = next(r for r in rows if r["cell"] == "PPO, Std 0.3" and r["metric"] == "performance")
    assert float(row["difference_estimate"]) == pytest.approx(-20.0) and row["verdict"] == "differs"
    latex = run("latex")
    assert r"\begin{tabular}" in latex and "mujoco $-$ pybullet" in latex
    assert "mujoco engine against the pybullet reference" in run("terminal")


def test_render_keeps_notes_apart_for_machine_formats(engines_db):
    text, notes = render_report(comparison_report(PHYSICS, [engines_db], ENV), "json")
    assert "equivalent" in notes and "equivalent within" not in text


@pytest.mark.parametrize("present, missing", [(None, "mujoco"), ("mujoco", "pybullet")])
def test_one_engine_only_is_a_one_line_error(cli, tmp_path, present, missing):
    db = Database(str(tmp_path / "one.sqlite"))
    _store(db, present)
    code, out, err = cli("report", "--table", "physics", "--env", ENV, "--db", db.url)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and f"no {missing} runs of {ENV}" in err
    if missing == "mujoco":
        assert "--physics mujoco" in err


def test_trainers_table_keeps_engines_apart(tmp_path):
    """The trainers comparison pairs MuJoCo cells with MuJoCo cells only (the cell's physics coordinate)."""
    from taskexp.reporting.comparison import TRAINERS

    db = Database(str(tmp_path / "trainers.sqlite"))
    add_runs(db, ENV, "ppo", 1.0, None, performance=spread(70.0, N, 1.0))
    add_runs(db, ENV, "ppo", 1.0, None, performance=spread(70.0, N, 1.0), trainer="batched", physics="mujoco")
    with pytest.raises(Exception, match="no cell of tiago-reach-v1 has runs of both trainers"):
        comparison_report(TRAINERS, [db], ENV)


def test_cli_draws_both_engines_curves(cli, engines_db, tmp_path):
    out_file = tmp_path / "physics.png"
    code, _, err = cli("plot", "physics", "--env", ENV, "--out", out_file, "--db", engines_db.url)
    assert code == 0 and out_file.stat().st_size > 0, err


def test_paired_numbers_are_the_paired_t_mcnemar_and_tango_values(engines_db):
    """``--paired``: seed s of one engine against seed s of the other (add_runs stores seeds 0..N−1 in order)."""
    import scipy.stats

    from taskexp.stats import mcnemar_exact, tango_difference_ci95

    report = comparison_report(PHYSICS, [engines_db], ENV, paired=True)
    records = _records(report)
    assert "paired by seed" in report.title and "McNemar's exact test" in report.notes[0]
    for cell in (TAAS, PPO):
        (a_perf, a_won, a_norm), (b_perf, b_won, b_norm) = SAMPLES[cell][None], SAMPLES[cell]["mujoco"]
        for metric, a, b in (("performance", a_perf, b_perf), ("action-norm", a_norm, b_norm)):
            record = records[(cell[0], metric)]
            expected = scipy.stats.ttest_rel(b, a)
            assert record["paired"] and record["statistic"] == "paired_t"
            if np.ptp(b - a) > 1e-9:
                assert record["p_value"] == pytest.approx(expected.pvalue, rel=1e-9)
                ci = expected.confidence_interval()
                assert (record["difference"]["low"], record["difference"]["high"]) == pytest.approx((ci.low, ci.high))
        a, b = np.array(successes(a_won, N)), np.array(successes(b_won, N))
        counts = (int((a & b).sum()), int((a & ~b).sum()), int((~a & b).sum()), int((~a & ~b).sum()))
        record = records[(cell[0], "success")]
        assert record["statistic"] == "mcnemar_exact"
        assert record["p_value"] == pytest.approx(mcnemar_exact(counts[1], counts[2]).p_value)
        assert record["difference"] == pytest.approx(vars(tango_difference_ci95(*counts)))


def test_paired_comparison_uses_only_the_seeds_both_engines_ran(tmp_path):
    db = Database(str(tmp_path / "seeds.sqlite"))
    add_runs(db, ENV, "ppo", 1.0, None, performance=spread(70.0, 6, 1.0))
    add_runs(db, ENV, "ppo", 1.0, None, performance=spread(70.0, 6, 1.0) + 0.5, physics="mujoco", first_seed=2)
    (record,) = [r for r in comparison_report(PHYSICS, [db], ENV, paired=True).records
                 if r["table"] == "physics:performance"]
    assert record["ours"]["n"] == record["reference"]["n"] == 4  # seeds 2..5


def test_paired_is_refused_by_other_tables(cli, engines_db):
    code, _, err = cli("report", "--table", "performance", "--paired", "--env", ENV, "--db", engines_db.url)
    assert code == 2 and "--paired applies to --table trainers and physics" in err
