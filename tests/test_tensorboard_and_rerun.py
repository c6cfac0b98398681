"""Issue 19: TensorBoard event logs of both trainers (``--tensorboard``), machine provenance and ``taskexp rerun``."""

from __future__ import annotations

import json

import pytest

from taskexp.agents.config import RunConfig
from taskexp.storage import Database
from taskexp.storage.provenance import config_key
from jobs_helpers import rows_of

pytest.importorskip("tensorboard")

RUN = ["--env", "planar-reach", "--std", "0.7", "--steps", "6000"]  # two updates of 10 × 300 steps
UPDATE = 3000
ROLLOUT_TAGS = {"rollout/ep_rew_mean", "rollout/ep_len_mean"}
TRAIN_TAGS = {"train/loss", "train/policy_gradient_loss", "train/value_loss", "train/entropy_loss",
              "train/approx_kl", "train/clip_fraction", "train/std"}
EVAL_TAGS = {"eval/mean_reward", "eval/performance", "eval/success", "eval/rms_action_norm"}


def scalars(directory) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(directory))
    events.Reload()
    return {tag: [(event.step, event.value) for event in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def check_log(directory, rows: dict[str, list[dict]], updates: int = 2) -> dict:
    """The event log's tags and values against the stored rows (float32 in the event file)."""
    logged = scalars(directory)
    assert set(logged) >= ROLLOUT_TAGS | TRAIN_TAGS | EVAL_TAGS, sorted(logged)
    train_curve, curve = rows["train_curve"][0], rows["curve"][0]
    assert [step for step, _ in logged["rollout/ep_rew_mean"]] == [step + UPDATE for step in train_curve["step"]]
    assert [value for _, value in logged["rollout/ep_rew_mean"]] == pytest.approx(train_curve["mean_return"])
    assert [step for step, _ in logged["eval/mean_reward"]] == curve["step"]
    assert [value for _, value in logged["eval/mean_reward"]] == pytest.approx(curve["mean_return"])
    assert [value for _, value in logged["eval/rms_action_norm"]] == pytest.approx(curve["rms_action_norm"], rel=1e-6)
    for tag in TRAIN_TAGS:
        assert [step for step, _ in logged[tag]] == [UPDATE * (k + 1) for k in range(updates)], tag
    assert all(value > 0 for _, value in logged["train/std"])
    return logged


@pytest.mark.parametrize("trainer", ["sb3", "batched"])
def test_train_writes_an_event_log_with_sb3_names_matching_the_stored_curves(cli, tmp_db_path, tmp_path, trainer):
    board = tmp_path / "board"
    code, _, err = cli("train", *RUN, "--method", "ppo", "--seed", "3", "--trainer", trainer,
                       "--tensorboard", board, "--db", tmp_db_path)
    assert code == 0, err
    database = Database(str(tmp_db_path), create=False)
    (job,) = database.jobs(kind="train")
    config = RunConfig("planar-reach", "ppo", std=0.7, seed=3, steps=6000, trainer=trainer)
    assert job.key == config_key(config.to_config())  # the directory is no part of the key
    assert "tensorboard" not in json.dumps(job.config)
    cell = "ppo_std0.7" + ("_sb3" if trainer == "sb3" else "") + "_steps6000"
    check_log(board / "planar-reach" / cell / "seed3", rows_of(database, job.id))
    machine = job.versions["machine"]
    assert machine["cpu"] and machine["torch_threads"] == 1 and machine["torch_parallel"].startswith("backend")
    assert "provenance" not in rows_of(database, job.id)


def test_a_batched_group_logs_each_agent_and_trains_the_same_with_or_without_logs(tmp_path):
    from taskexp.trainers.batched import train_group

    configs = [RunConfig("planar-reach", "taas", std=std, seed=seed, steps=6000, nsr=50.0, trainer="batched",
                         curve_every=1) for seed, std in ((1, 1.0), (2, 0.5))]
    logged = train_group(configs, tensorboard=str(tmp_path / "board"))
    plain = train_group(configs)
    for with_log, without in zip(logged, plain, strict=True):
        assert [row for row in with_log if row[0] != "summary"] == [row for row in without if row[0] != "summary"]
    for config, rows in zip(configs, logged, strict=True):
        cell = f"taas_std{config.std:g}_nsr50_steps6000"
        directory = tmp_path / "board" / "planar-reach" / cell / f"seed{config.seed}"
        by_kind = {kind: [data] for kind, data in rows}
        events = scalars(directory)
        steps = [step for step, _ in events["eval/mean_reward"]]
        assert steps == [0, UPDATE, 2 * UPDATE] == by_kind["curve"][0]["step"]
        assert [value for _, value in events["eval/mean_reward"]] == pytest.approx(by_kind["curve"][0]["mean_return"])
        assert [value for _, value in events["rollout/ep_rew_mean"]] == pytest.approx(
            by_kind["train_curve"][0]["mean_return"])
        assert "train/std" not in events and {"train/loss", "train/approx_kl", "train/clip_fraction"} <= set(events)


def test_a_sweep_writes_one_event_log_per_run(cli, tmp_db_path, tmp_path):
    board = tmp_path / "board"
    code, _, err = cli("sweep", "--env", "planar-reach", "--method", "ppo", "--std", "0.7", "--seeds", "2",
                       "--steps", "3000", "--workers", "0", "--tensorboard", board, "--db", tmp_db_path)
    assert code == 0, err
    runs = sorted(path.relative_to(board).as_posix() for path in board.glob("*/*/seed*"))
    assert runs == ["planar-reach/ppo_std0.7_steps3000/seed0", "planar-reach/ppo_std0.7_steps3000/seed1"]
    database = Database(str(tmp_db_path), create=False)
    for job in database.jobs(kind="train"):
        logged = scalars(board / "planar-reach" / "ppo_std0.7_steps3000" / f"seed{job.seed}")
        curve = rows_of(database, job.id)["train_curve"][0]
        assert [value for _, value in logged["rollout/ep_rew_mean"]] == pytest.approx(curve["mean_return"])


def test_tensorboard_refuses_a_file(cli, tmp_db_path, tmp_path):
    target = tmp_path / "file"
    target.write_text("")
    code, out, err = cli("train", *RUN, "--method", "ppo", "--tensorboard", target, "--db", tmp_db_path)
    assert code == 2 and out == "" and "is not a directory" in err and not tmp_db_path.exists()


# ---- rerun ---------------------------------------------------------------------------------------


def rerun(cli, *argv) -> dict:
    code, out, err = cli("rerun", *argv, "--json")
    assert code == 0, err
    return json.loads(out)


@pytest.mark.parametrize("trainer", ["sb3", "batched"])
def test_a_rerun_of_a_run_trained_alone_is_identical(cli, tmp_db_path, tmp_path, trainer):
    argv = ["--env", "planar-reach", "--std", "0.7", "--steps", "3000", "--method", "ppo", "--seed", "4"]
    assert cli("train", *argv, "--trainer", trainer, "--db", tmp_db_path)[0] == 0
    before = tmp_db_path.read_bytes()
    into = tmp_path / "rerun.sqlite"
    result = rerun(cli, "--job", "1", "--db", tmp_db_path, "--into", into)
    assert result["identical"] and result["provenance"] == [] and result["machine_recorded"]
    assert not result["rerun_alone"] and result["group_size"] == 1
    names = [d["name"] for d in result["others"]]
    assert names == ["train_curve (largest |Δ|)", "curve (largest |Δ|)", "policy (parameters sha256)"]
    assert [d["name"] for d in result["evaluations"]["deterministic"]] == ["performance", "success",
                                                                          "rms_action_norm", "mean_return"]
    assert tmp_db_path.read_bytes() == before  # the source is only read
    assert len(Database(str(into), create=False).jobs(kind="train")) == 1
    code, out, _ = cli("rerun", "--job", "1", "--db", tmp_db_path)  # text, into a temporary database
    assert code == 0 and "identical: the rerun reproduces every compared number bit for bit" in out
    assert "provenance: the same versions, commit and machine" in out


def test_a_rerun_of_a_batched_seed_of_a_group_trains_it_alone_and_is_identical(cli, tmp_db_path):
    code, _, err = cli("sweep", "--env", "planar-reach", "--method", "ppo", "--std", "0.7", "--seeds", "2",
                       "--steps", "3000", "--workers", "0", "--db", tmp_db_path)
    assert code == 0, err
    code, out, err = cli("rerun", "--job", "2", "--db", tmp_db_path)
    assert code == 0, err
    assert "trained in a batched group of 2 runs; this rerun trains it alone, which gives the same numbers" in out
    assert "identical: the rerun reproduces every compared number bit for bit" in out


def test_a_rerun_of_a_batched_job_stored_before_batch_invariance_says_it_may_differ(cli, tmp_db_path):
    import sqlite3

    code, _, err = cli("sweep", "--env", "planar-reach", "--method", "ppo", "--std", "0.7", "--seeds", "2",
                       "--steps", "3000", "--workers", "0", "--db", tmp_db_path)
    assert code == 0, err
    with sqlite3.connect(tmp_db_path) as connection:  # as the code before issue 19 stored it: no batch_invariant
        (count,) = connection.execute("select count(*) from results where kind = 'summary' "
                                      "and json_extract(data, '$.batch_invariant') = 1").fetchone()
        connection.execute("update results set data = json_remove(data, '$.batch_invariant') where kind = 'summary'")
    assert count == 2
    result = rerun(cli, "--job", "2", "--db", tmp_db_path)
    assert result["group_size"] == 2 and result["rerun_alone"] and not result["expect_identical"]
    code, out, err = cli("rerun", "--job", "2", "--db", tmp_db_path)
    assert code == 0, err
    assert "trained in a batched group of 2 runs before the batched trainer was batch-invariant" in out
    assert "not expected to be identical" in out


def test_rerun_refuses_bad_input_in_one_line_writing_nothing(cli, tmp_db_path, tmp_path):
    argv = ["--env", "planar-reach", "--std", "0.7", "--steps", "3000", "--method", "ppo", "--seed", "5"]
    assert cli("train", *argv, "--trainer", "sb3", "--db", tmp_db_path)[0] == 0
    assert cli("evaluate", "--job", "1", "--db", tmp_db_path)[0] == 0  # job 2: an evaluation
    before = tmp_db_path.read_bytes()
    into = tmp_path / "into.sqlite"

    def refused(*argv, message: str) -> None:
        code, out, err = cli("rerun", *argv)
        assert code == 2 and out == "", (code, out, err)
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and message in err, err

    refused("--job", "9", "--db", tmp_db_path, "--into", into, message="no job 9")
    refused("--job", "2", "--db", tmp_db_path, "--into", into, message="job 2 is not a training run")
    refused("--job", "1", "--db", tmp_db_path, "--into", tmp_db_path, message="is the source database")
    refused("--job", "1", "--db", tmp_path / "missing.sqlite", message="no database at")
    assert not into.exists() and not (tmp_path / "missing.sqlite").exists()
    assert tmp_db_path.read_bytes() == before
