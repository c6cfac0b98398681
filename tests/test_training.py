"""End-to-end learning: a short PPO run with TAAS improves on an easy trial; the CLI stores a run."""

from __future__ import annotations

import pytest

from taskexp.agents.config import RunConfig
from taskexp.trainers.sb3 import train
from taskexp.storage import Database

# Seed 297's trial starts 0.67 from the goal centre (radius 0.5): easy, so a few updates must help.
EASY_SEED = 297


def test_short_taas_run_learns_on_an_easy_trial():
    config = RunConfig("planar-reach", "taas", std=0.5, nsr=50.0, power=0.0, seed=EASY_SEED, steps=30_000,
                       curve_every=5, curve_episodes=10)
    rows = train(config)
    curve = next(data for kind, data in rows if kind == "curve")
    stochastic = next(data for kind, data in rows if kind == "eval" and data["mode"] == "stochastic")
    assert curve["step"] == [0, 15_000, 30_000]
    # The untrained policy (mean action ≈ 0) rarely touches the goal; after 10 updates it stays there longer.
    assert stochastic["mean_return"] > curve["mean_return"][0] + 50, (curve, stochastic)
    training = next(data for kind, data in rows if kind == "train_curve")
    assert training["step"] == list(range(0, 30_000, 3_000)) and training["episodes"] == 10
    # The training episodes tell the same story at no extra cost.
    assert training["mean_return"][-1] > training["mean_return"][0] + 50, training
    deterministic = next(data for kind, data in rows if kind == "eval" and data["mode"] == "deterministic")
    assert deterministic["success"], deterministic  # the mean action now holds the end-effector in the goal
    summary = next(data for kind, data in rows if kind == "summary")
    assert summary["steps"] >= 30_000


def test_training_is_reproducible_end_to_end():
    config = RunConfig("planar-reach", "ppo", std=1.0, nsr=None, power=None, seed=3, steps=3_000, curve_every=1)
    first, second = train(config), train(config)
    strip = lambda rows: [(kind, data) for kind, data in rows if kind != "summary"]  # noqa: E731
    assert strip(first) == strip(second)


def test_train_command_stores_and_reuses_a_run(cli, tmp_db):
    argv = ["train", "--method", "taas", "--nsr", "90", "--std", "0.7", "--seed", "1", "--steps", "3000",
            "--db", tmp_db]
    code, out, err = cli(*argv)
    assert code == 0, err
    assert "stochastic:" in out and "deterministic:" in out
    jobs = Database(tmp_db).jobs(kind="train")
    assert len(jobs) == 1 and jobs[0].status == "done"
    assert jobs[0].config["hyperparameters"]["batch_size"] == 300  # our choice, stored with the run
    code, out, err = cli(*argv)
    assert code == 0 and "reused" in err
    assert len(Database(tmp_db).jobs(kind="train")) == 1


@pytest.mark.parametrize("argv, message", [
    (["--method", "sac"], "unknown method"),
    (["--std", "-1"], "--std must be a positive finite number"),
    (["--std", "nan"], "--std must be a positive finite number"),
    (["--nsr", "120"], "--nsr must be a percentage in [0, 100]"),
    (["--method", "ppo", "--nsr", "50"], "--nsr does not apply to method ppo (only to taas)"),
    (["--power", "inf"], "--power must be a number in [-20, 20]"),
    (["--steps", "0"], "--steps must be a whole number"),
    (["--seed", "-1"], "--seed must be a whole number"),
    (["--seed", "99999999999999999999"], "--seed must be a whole number"),
    (["--trainer", "jax"], "--trainer must be one of"),
    (["--env", "moon"], "unknown env"),
])
def test_train_rejects_bad_input_in_one_line(cli, tmp_db, argv, message):
    code, _, err = cli("train", *argv, "--db", tmp_db)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
