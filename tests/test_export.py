"""``taskexp export`` (issue 19): runs, metrics and curves as tidy tables, read back with pandas."""

from __future__ import annotations

import importlib.util

import pandas as pd
import pytest

from taskexp.agents.config import RunConfig
from taskexp.storage import Database
from taskexp.storage.artifacts import artifact_row


def evaluation(mode: str, value: float) -> dict:
    return {"mode": mode, "episodes": 10, "mean_return": value, "performance": value / 2, "success": value >= 100,
            "rms_action_norm": 0.5}


def store_run(db: Database, seed: int, value: float, force: bool = False, policy: bool = True) -> int:
    config = RunConfig("planar-reach", "taas", std=0.7, nsr=50.0, seed=seed, steps=6000, trainer="sb3").to_config()
    job_id = db.start_job(config, force=force)
    rows = [("eval", evaluation("stochastic", value)), ("eval", evaluation("deterministic", value + 1)),
            ("curve", {"step": [0, 3000], "mean_return": [1.0, value], "performance": [0.5, value / 2],
                       "success": [False, value >= 100], "rms_action_norm": [0.4, 0.5], "episodes": 10}),
            ("train_curve", {"step": [0, 3000], "mean_return": [2.0, 3.0], "performance": [1.0, 1.5], "episodes": 10}),
            ("summary", {"steps": 6000, "wall_s": 2.0, "steps_per_s": 3000.0, "trainer": "sb3"})]
    if policy:
        rows.append(("policy", artifact_row(f"policy {seed} {value}".encode(), "sb3-zip", trainer="sb3")))
    db.finish_job(job_id, rows)
    return job_id


@pytest.fixture
def database(tmp_db_path) -> str:
    db = Database(str(tmp_db_path))
    store_run(db, 0, 150.0)
    store_run(db, 1, 20.0, policy=False)  # a run stored before policies were
    store_run(db, 0, 160.0, force=True)  # a second attempt of seed 0
    train = db.jobs(kind="train")[0]
    evaluate = db.start_job({"kind": "evaluate", "env": "planar-reach", "method": "taas", "job": train.key,
                             "policy": "0" * 64, "episodes": 10, "mode": "stochastic", "seed": 1_000_003})
    db.finish_job(evaluate, [("eval", evaluation("stochastic", 150.0)), ("summary", {"job": train.id})])
    pending = RunConfig("planar-reach", "ppo", std=0.7, seed=9, steps=6000).to_config()
    db.ensure_job(pending)  # not finished: not exported
    return str(tmp_db_path)


def test_csv_export_reads_back_as_tidy_tables(cli, database, tmp_path):
    out = tmp_path / "export"
    code, stdout, err = cli("export", "--db", database, "--format", "csv", "--out", out)
    assert code == 0, err
    assert "runs: 3 rows" in stdout and "metrics: 28 rows" in stdout and "curves: 36 rows" in stdout
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs["job_id"]) == [1, 2, 3] and list(runs["attempt"]) == [0, 0, 1]
    assert list(runs["latest"]) == [False, True, True]  # job 3 is the newer attempt of job 1's key
    assert list(runs["seed"]) == [0, 1, 0] and set(runs["method"]) == {"taas"} and list(runs["nsr"]) == [50.0] * 3
    assert list(runs["hyperparameters.batch_size"]) == [300] * 3
    assert list(runs["stochastic.mean_return"]) == [150.0, 20.0, 160.0]
    assert list(runs["deterministic.success"]) == [True, False, True]
    assert list(runs["summary.steps"]) == [6000] * 3
    assert runs["policy.format"].isna().tolist() == [False, True, False]
    assert runs.loc[0, "policy.bytes"] == len(b"policy 0 150.0")

    metrics = pd.read_csv(out / "metrics.csv")
    assert list(metrics.columns) == ["job_id", "job_kind", "run_job_id", "mode", "episodes", "metric", "value"]
    wide = metrics.pivot_table(index=["job_id", "mode"], columns="metric", values="value")
    assert wide.loc[(1, "deterministic"), "mean_return"] == 151.0 and wide.loc[(2, "stochastic"), "success"] == 0
    evaluated = metrics[metrics["job_kind"] == "evaluate"]
    assert set(evaluated["job_id"]) == {4} and set(evaluated["run_job_id"]) == {1} and len(evaluated) == 4

    curves = pd.read_csv(out / "curves.csv")
    assert list(curves.columns) == ["job_id", "curve", "step", "metric", "value"]
    assert set(curves["curve"]) == {"curve", "train_curve"}
    point = curves.query("job_id == 3 and curve == 'curve' and step == 3000 and metric == 'mean_return'")
    assert point["value"].tolist() == [160.0]
    assert len(curves.query("curve == 'train_curve'")) == 3 * 2 * 2  # 3 runs × 2 points × 2 metrics
    assert curves.groupby(["job_id", "curve", "metric"]).size().eq(2).all()


def test_parquet_export_reads_back(cli, database, tmp_path):
    pytest.importorskip("pyarrow")
    out = tmp_path / "parquet"
    code, _, err = cli("export", "--db", database, "--format", "parquet", "--out", out)
    assert code == 0, err
    assert pd.read_parquet(out / "runs.parquet")["stochastic.mean_return"].tolist() == [150.0, 20.0, 160.0]
    assert len(pd.read_parquet(out / "curves.parquet")) == 36


def test_parquet_without_pyarrow_is_one_line_naming_it(cli, database, tmp_path, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    out = tmp_path / "nothing"
    code, stdout, err = cli("export", "--db", database, "--format", "parquet", "--out", out)
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1
    assert "needs the pyarrow package" in err and not out.exists()


def test_export_refuses_bad_input_and_changes_no_database(cli, database, tmp_path):
    before = (tmp_path / "results.sqlite").read_bytes()
    code, _, err = cli("export", "--db", database, "--format", "xlsx", "--out", tmp_path / "x")
    assert code == 2 and "--format must be one of csv, parquet" in err
    code, _, err = cli("export", "--db", tmp_path / "missing.sqlite", "--out", tmp_path / "x")
    assert code == 2 and "no database" in err and not (tmp_path / "missing.sqlite").exists()
    (tmp_path / "file").write_text("")
    code, _, err = cli("export", "--db", database, "--out", tmp_path / "file")
    assert code == 2 and "is a file" in err
    assert (tmp_path / "results.sqlite").read_bytes() == before


def test_an_empty_database_exports_empty_tables(cli, tmp_db_path, tmp_path):
    Database(str(tmp_db_path))
    code, stdout, err = cli("export", "--db", tmp_db_path, "--out", tmp_path / "empty")
    assert code == 0, err
    assert pd.read_csv(tmp_path / "empty" / "runs.csv").empty and "runs: 0 rows" in stdout
