"""Policy artifacts (issue 19): the content-addressed store, policies stored with every run, the batched
state dict in an SB3 policy, and ``taskexp evaluate`` reproducing a run's stored evaluation."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import torch

from taskexp.agents.config import RunConfig
from taskexp.errors import TaskexpError
from taskexp.storage import Database
from taskexp.storage.artifacts import BLOB, ArtifactStore, artifact_row, sha256, store_folder
from taskexp.storage.provenance import config_key
from jobs_helpers import rows_of

RUN = ["--env", "planar-reach", "--std", "0.7", "--steps", "3000"]


def evaluated(cli, db: str, job_id: int, *extra: str) -> dict:
    code, out, err = cli("evaluate", "--job", job_id, "--db", db, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


# ---- the store --------------------------------------------------------------------------------------


def test_store_is_content_addressed_checked_and_leaves_no_temporary_files(tmp_path):
    store = ArtifactStore(tmp_path / "x.artifacts")
    data = b"policy bytes" * 100
    digest = store.put(data)
    assert digest == sha256(data) and store.put(data) == digest  # the same content: the same name, kept
    assert [p.name for p in store.folder.iterdir()] == [digest]
    assert store.get(digest, len(data)) == data
    (store.folder / digest).write_bytes(data[:-1] + b"!")
    with pytest.raises(TaskexpError, match="corrupt \\(checksum mismatch"):
        store.get(digest)
    assert store.put(data) == digest and store.get(digest) == data  # a damaged file is replaced by a good copy
    with pytest.raises(TaskexpError, match="is missing"):
        store.get(sha256(b"other"))
    with pytest.raises(TaskexpError, match="not a SHA-256"):
        store.get("../../etc/passwd")


def test_the_store_lies_beside_the_database_or_where_the_environment_says(tmp_path, monkeypatch):
    assert store_folder(tmp_path / "results.sqlite") == tmp_path / "results.artifacts"
    assert store_folder(None) is None
    assert Database("sqlite://").artifacts is None
    monkeypatch.setenv("TASKEXP_ARTIFACTS", str(tmp_path / "elsewhere"))
    assert Database("sqlite://").artifacts.folder == tmp_path / "elsewhere"


def test_finish_job_writes_the_bytes_and_stores_the_row_without_them(tmp_db_path, caplog):
    db = Database(str(tmp_db_path))
    config = {"kind": "call", "target": "x:y", "n": 1}
    job_id = db.start_job(config)
    row = artifact_row(b"abc", "sb3-zip", method="ppo")
    db.finish_job(job_id, [("eval", {"mode": "stochastic"}), ("policy", row)])
    stored = rows_of(db, job_id)["policy"][0]
    assert BLOB not in stored and stored == {"sha256": sha256(b"abc"), "bytes": 3, "format": "sb3-zip", "method": "ppo"}
    assert db.artifacts.get(stored["sha256"]) == b"abc"
    assert (tmp_db_path.parent / "results.artifacts" / stored["sha256"]).is_file()
    other = db.start_job({**config, "n": 2})
    db.finish_job(other, [("policy", artifact_row(b"def", "sb3-zip"))], artifacts=False)  # --no-save-policy
    assert "policy" not in rows_of(db, other) and not db.artifacts.path(sha256(b"def")).exists()
    memory = Database("sqlite://")
    job_id = memory.start_job(config)
    with caplog.at_level(logging.WARNING, logger="taskexp.storage"):
        memory.finish_job(job_id, [("policy", artifact_row(b"abc", "sb3-zip"))])
    assert "no artifact store" in caplog.text and "policy" not in rows_of(memory, job_id)


# ---- runs store their policies; evaluate reproduces them ----------------------------------------------


@pytest.mark.parametrize(("method", "trainer"), [("taas", "sb3"), ("ppo", "batched")])
def test_evaluate_reproduces_the_stored_evaluation_exactly(cli, tmp_db_path, method, trainer):
    db = str(tmp_db_path)
    options = ["--nsr", "50"] if method == "taas" else []
    code, out, err = cli("train", *RUN, "--method", method, *options, "--seed", "1", "--trainer", trainer, "--db", db)
    assert code == 0, err
    assert "policy:" in out
    stored = rows_of(Database(db), 1)
    policy = stored["policy"][0]
    assert policy["format"] == ("sb3-zip" if trainer == "sb3" else "batched-state-dict")
    assert policy["trainer"] == trainer and policy["method"] == method and policy["parameters"] > 1000
    artifact = tmp_db_path.parent / "results.artifacts" / policy["sha256"]
    assert artifact.stat().st_size == policy["bytes"] and sha256(artifact.read_bytes()) == policy["sha256"]
    for mode in ("stochastic", "deterministic"):
        again = evaluated(cli, db, 1, "--mode", mode)
        expected = next(row for row in stored["eval"] if row["mode"] == mode)
        assert {key: again[key] for key in expected} == expected  # exactly: same episodes, same random stream
        assert again["seed"] == 1 + 1_000_003 and not again["reused"]
    database = Database(db)
    jobs = database.jobs(kind="evaluate")
    assert len(jobs) == 2 and {job.config["mode"] for job in jobs} == {"stochastic", "deterministic"}
    train_job = database.jobs(kind="train")[0]
    assert jobs[0].config == {"kind": "evaluate", "env": "planar-reach", "method": method, "job": train_job.key,
                              "policy": policy["sha256"], "episodes": 10, "mode": "stochastic", "seed": 1_000_004}
    assert rows_of(database, jobs[0].id)["summary"][0]["job"] == 1
    assert evaluated(cli, db, 1)["reused"]  # an identical evaluation is reused
    other = evaluated(cli, db, 1, "--episodes", "3", "--seed", "5")
    assert other["episodes"] == 3 and not other["reused"] and len(Database(db).jobs(kind="evaluate")) == 3


def test_no_save_policy_stores_none_and_keeps_the_job_key(cli, tmp_db_path):
    db = str(tmp_db_path)
    code, out, err = cli("train", *RUN, "--method", "ppo", "--seed", "2", "--no-save-policy", "--db", db)
    assert code == 0, err
    assert "policy:" not in out
    (job,) = Database(db).jobs(kind="train")
    assert job.key == config_key(RunConfig("planar-reach", "ppo", std=0.7, seed=2, steps=3000).to_config())
    assert "save_policy" not in json.dumps(job.config)
    assert "policy" not in rows_of(Database(db), job.id)
    assert not (tmp_db_path.parent / "results.artifacts").exists()
    code, out, err = cli("evaluate", "--job", job.id, "--db", db)
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [err.strip()] and f"job {job.id} has no stored policy" in err
    assert Database(db).jobs(kind="evaluate") == []


def test_evaluate_refuses_bad_input_in_one_line_storing_nothing(cli, tmp_db_path, tmp_path):
    db = str(tmp_db_path)
    assert cli("train", *RUN, "--method", "ppo", "--seed", "3", "--db", db)[0] == 0
    policy = rows_of(Database(db), 1)["policy"][0]
    artifact = tmp_db_path.parent / "results.artifacts" / policy["sha256"]
    good = artifact.read_bytes()
    artifact.write_bytes(good[:100] + bytes([good[100] ^ 1]) + good[101:])

    def refused(*argv, message: str, database: str = db) -> None:
        code, out, err = cli("evaluate", *argv, "--db", database)
        assert code == 2 and out == "", (code, out, err)
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and message in err, err

    refused("--job", "1", message="is corrupt (checksum mismatch")
    artifact.unlink()
    refused("--job", "1", message="is missing")
    artifact.write_bytes(good)
    refused("--job", "7", message="no job 7")
    refused("--job", "1", "--mode", "greedy", message="--mode must be one of stochastic, deterministic")
    refused("--job", "1", "--episodes", "0", message="--episodes must be a whole number")
    missing = tmp_path / "missing.sqlite"
    refused("--job", "1", message="no database at", database=str(missing))
    assert not missing.exists()
    assert Database(db).jobs(kind="evaluate") == []
    assert evaluated(cli, db, 1)["episodes"] == 10  # with the artifact restored it evaluates
    refused("--job", "2", message="is not a training run")  # job 2 is that evaluation


def test_train_refuses_a_database_without_an_artifact_store(cli):
    code, _, err = cli("train", *RUN, "--method", "ppo", "--db", "sqlite://")
    assert code == 2 and "has no artifact store" in err and "--no-save-policy" in err


def test_a_sweep_stores_one_policy_per_run_and_none_with_no_save_policy(cli, tmp_path):
    grid = ["sweep", "--env", "planar-reach", "--method", "ppo", "--std", "0.7", "--seeds", "2", "--steps", "3000",
            "--workers", "0"]
    saved, unsaved = tmp_path / "saved.sqlite", tmp_path / "unsaved.sqlite"
    assert cli(*grid, "--db", saved)[0] == 0
    assert cli(*grid, "--no-save-policy", "--db", unsaved)[0] == 0
    policies = [rows_of(Database(str(saved)), job.id)["policy"][0] for job in Database(str(saved)).jobs()]
    assert len({policy["sha256"] for policy in policies}) == 2
    assert sorted(p.name for p in (tmp_path / "saved.artifacts").iterdir()) == sorted(p["sha256"] for p in policies)
    assert not (tmp_path / "unsaved.artifacts").exists()
    assert [job.key for job in Database(str(saved)).jobs()] == [job.key for job in Database(str(unsaved)).jobs()]
    # the batched seeds of one group were evaluated alone: equal to float rounding
    job = Database(str(saved)).jobs()[1]
    stored = next(row for row in rows_of(Database(str(saved)), job.id)["eval"] if row["mode"] == "deterministic")
    again = evaluated(cli, str(saved), job.id, "--mode", "deterministic")
    assert again["mean_return"] == pytest.approx(stored["mean_return"], rel=1e-6)


# ---- the batched agent as an SB3 policy ---------------------------------------------------------------


@pytest.mark.parametrize("method", ["ppo", "taas"])
def test_a_batched_agent_reloads_into_the_sb3_policy_of_its_method(method):
    from taskexp.agents.policies import BATCHED_STATE_DICT, batched_artifact
    from taskexp.trainers.batched import BatchedPPO
    from taskexp.trainers.policies import load_policy

    options = {"nsr": 50.0} if method == "taas" else {}
    configs = [RunConfig("planar-reach", method, std=std, seed=seed, steps=3000, trainer="batched", **options)
               for seed, std in ((4, 1.0), (5, 0.5))]
    group = BatchedPPO(configs)
    rollout = group.collect_rollout()
    group.train(rollout)  # one update: weights away from their initialisation, action-net bias ≠ 0
    row = batched_artifact(group.policy.sb3_state_dict(1), configs[1])
    policy = load_policy(configs[1], row[BLOB], BATCHED_STATE_DICT)
    obs = rollout.obs[::30, 1].reshape(-1, rollout.obs.shape[-1])  # 100 observations agent 1 met
    stacked = obs.expand(2, *obs.shape)
    with torch.no_grad():
        mean, values = group.policy.forward(stacked)
        actions = mean + 0.3 * torch.randn(mean.shape, generator=torch.Generator().manual_seed(0))
        _, log_prob, _ = group.policy.evaluate_actions(stacked, actions, group.policy.head.features(stacked), False)
        sb3_actions, _ = policy.predict(obs.numpy(), deterministic=True)
        sb3_values = policy.predict_values(obs).squeeze(-1)
        _, sb3_log_prob, _ = policy.evaluate_actions(obs, actions[1])
    np.testing.assert_allclose(sb3_actions, np.clip(mean[1].numpy(), group.low, group.high), rtol=1e-5, atol=1e-6)
    mean_action = policy._predict(obs, deterministic=True).detach().numpy()
    np.testing.assert_allclose(mean_action, mean[1].numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(sb3_values.numpy(), values[1].numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(sb3_log_prob.numpy(), log_prob[1].numpy(), rtol=1e-4, atol=1e-4)
    assert not np.allclose(values[0].numpy(), values[1].numpy())  # agent 1's slice, not agent 0's
    group.close()


def test_a_policy_of_another_method_is_refused(tmp_path):
    from taskexp.agents.policies import BATCHED_STATE_DICT, batched_artifact
    from taskexp.trainers.policies import load_policy
    from taskexp.trainers.batched import BatchedPPO

    ppo = RunConfig("planar-reach", "ppo", std=0.7, seed=1, steps=3000, trainer="batched")
    group = BatchedPPO([ppo])
    row = batched_artifact(group.policy.sb3_state_dict(0), ppo)
    group.close()
    taas = RunConfig("planar-reach", "taas", nsr=50.0, std=0.7, seed=1, steps=3000, trainer="batched")
    with pytest.raises(TaskexpError, match="does not fit the run's taas policy"):
        load_policy(taas, row[BLOB], BATCHED_STATE_DICT)
    with pytest.raises(TaskexpError, match="cannot read the policy's state dict"):
        load_policy(ppo, b"not a state dict", BATCHED_STATE_DICT)


def test_runs_stored_before_policies_still_report(cli, tmp_path):
    """The schema-1 fixture (no policy rows) reports as before; evaluate says in one line that it has none."""
    import shutil

    fixture = Path(__file__).parent / "data" / "schema1.sqlite"
    copy = tmp_path / "old.sqlite"
    shutil.copy(fixture, copy)
    code, out, err = cli("report", "--table", "success", "--env", "planar-reach", "--db", copy)
    assert code == 0, err
    job = Database(str(copy), create=False).jobs(kind="train", status="done")[0]
    code, out, err = cli("evaluate", "--job", job.id, "--db", copy)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "has no stored policy" in err
