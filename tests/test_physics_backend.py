"""``--physics pybullet|mujoco`` for the TIAGo tasks (issue 17): configuration and job keys, the
environments on either backend, both trainers on MuJoCo, the CLI's refusal on planar reaching and
reports that keep MuJoCo runs apart from PyBullet's."""

from __future__ import annotations

import numpy as np
import pytest

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import make_group_vec_env, make_vec_env
from taskexp.envs import ENVIRONMENTS, get_env_spec
from taskexp.errors import ConfigError, TaskexpError
from taskexp.storage.provenance import config_key

TIAGO_ENVS = [name for name in ENVIRONMENTS if name.startswith("tiago")]


# ---- configuration ---------------------------------------------------------------------------


def test_physics_is_stored_only_where_it_is_not_pybullet():
    plain = RunConfig("tiago-reach-v1", "ppo", 1.0, 0, 1000)
    named = RunConfig("tiago-reach-v1", "ppo", 1.0, 0, 1000, physics="pybullet")
    mujoco = RunConfig("tiago-reach-v1", "ppo", 1.0, 0, 1000, physics="mujoco")
    assert plain.physics is None and named.physics is None and "physics" not in plain.to_config()
    assert named.to_config() == plain.to_config()
    assert mujoco.to_config()["physics"] == "mujoco"
    assert config_key(mujoco.to_config()) != config_key(plain.to_config())
    assert RunConfig.from_config(mujoco.to_config()) == mujoco


def test_env_specs_declare_their_engines():
    assert get_env_spec("planar-reach").physics == ()
    assert TIAGO_ENVS and all(get_env_spec(name).physics == ("pybullet", "mujoco") for name in TIAGO_ENVS)


@pytest.mark.parametrize("physics", ["mujoco", "pybullet"])
def test_planar_reach_refuses_an_engine(physics):
    with pytest.raises(TaskexpError, match="planar-reach has no physics engine"):
        RunConfig("planar-reach", "ppo", 1.0, 0, 1000, physics=physics)


def test_unknown_engine_is_a_config_error():
    with pytest.raises(ConfigError, match="physics must be one of pybullet, mujoco"):
        RunConfig("tiago-reach-v1", "ppo", 1.0, 0, 1000, physics="bullet")


def test_batched_groups_keep_engines_apart():
    from taskexp.trainers.batched import check_group

    runs = [RunConfig("tiago-reach-v1", "ppo", 1.0, seed, 1000, trainer="batched", physics=physics)
            for seed, physics in ((0, None), (1, "mujoco"))]
    with pytest.raises(TaskexpError, match="must agree"):
        check_group(runs)


# ---- environments ----------------------------------------------------------------------------


@pytest.mark.parametrize("env", ["tiago-reach-v1", "tiago-shelf-v1", "tiago-reach"])
def test_make_vec_env_builds_the_backend(env):
    from taskexp.envs.tiago.mujoco_sim import MujocoTiagoSim
    from taskexp.envs.tiago.sim import TiagoSim

    mj, pb = make_vec_env(env, 2, seed=3, physics="mujoco"), make_vec_env(env, 2, seed=3)
    try:
        assert all(isinstance(sim, MujocoTiagoSim) for sim in mj.get_attr("sim"))
        assert all(isinstance(sim, TiagoSim) for sim in pb.get_attr("sim"))
        obs_mj, obs_pb = mj.reset(), pb.reset()
        np.testing.assert_array_equal(mj.get_attr("goal"), pb.get_attr("goal"))  # goals come first, then starts
        same_start = env == "tiago-reach-v1"
        if same_start:  # the same trial for the same seed where the first start draw is accepted by both
            np.testing.assert_array_equal(obs_mj, obs_pb)
        elif env == "tiago-reach":
            # The known difference (mujoco_sim's docstring): seed 3's first draw keeps arm_1's housing 3 mm
            # above the torso, inside the 1 cm clearance; MuJoCo measures that exactly and draws again,
            # PyBullet reports positive distances only within ≈ 3 mm and accepts it.
            assert not np.array_equal(obs_mj, obs_pb)
        actions = np.tile(0.2 * pb.action_space.high, (2, 1))
        for _ in range(5):
            obs_mj, rewards_mj, _, infos_mj = mj.step(actions)
            obs_pb, rewards_pb, _, infos_pb = pb.step(actions)
        assert obs_mj.shape == obs_pb.shape and rewards_mj.shape == rewards_pb.shape
        if same_start:  # free-space motion from the same start: within mujoco_sim's tolerances
            np.testing.assert_allclose(obs_mj, obs_pb, atol=2e-3)
            ee = np.array([info["ee_position"] for info in infos_mj]) - [info["ee_position"] for info in infos_pb]
            assert np.abs(ee).max() < 1e-3
    finally:
        mj.close()
        pb.close()


def test_shelf_starts_are_collision_free_on_mujoco():
    """The shelf draws a new start every episode; on MuJoCo with exact distances (the known difference:
    PyBullet accepts some starts within 3 mm of the column top, so starts of one seed may differ)."""
    env = make_vec_env("tiago-shelf-v1", 3, seed=0, physics="mujoco")
    try:
        env.reset()
        for sim in env.get_attr("sim"):
            assert sim.configuration_is_free(sim.joint_angles(), 0.01)
    finally:
        env.close()


def test_group_env_copies_run_on_the_runs_engine():
    from taskexp.envs.tiago.mujoco_sim import MujocoTiagoSim

    group = make_group_vec_env("tiago-reach-v1", [0, 1], 2, physics="mujoco")
    try:
        assert group.num_envs == 4 and all(isinstance(sim, MujocoTiagoSim) for sim in group.get_attr("sim"))
    finally:
        group.close()


def test_vec_env_refuses_mixed_engines():
    from taskexp.envs.tiago.reach import TiagoReachEnv
    from taskexp.envs.tiago.vec import TiagoVecEnv

    envs = [TiagoReachEnv(version=1), TiagoReachEnv(version=1, physics="mujoco")]
    with pytest.raises(TaskexpError, match="same settings"):
        TiagoVecEnv(envs, 10)
    for env in envs:
        env.close()


def test_lock_step_mujoco_copies_evolve_as_each_alone():
    """The batched MuJoCo drive (one NumPy operation per substep over all worlds) gives each copy the
    trajectory it has alone, bit for bit, also against torso, floor and joint limits."""
    from taskexp.envs.tiago.reach import TiagoReachEnv

    rng = np.random.default_rng(1)
    envs = [TiagoReachEnv(version=1, physics="mujoco") for _ in range(3)]
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
    commands = rng.uniform(-1, 1, (120, 3, 7)) * envs[0].robot.action_limits
    together = np.array([envs[0].drive([env.sim for env in envs], c) for c in commands])
    for i, env in enumerate(envs):
        env.reset(seed=i)
        alone = np.array([env.step(c)[0] for c in commands[:, i]])
        np.testing.assert_array_equal(together[:, i].astype(np.float32), alone)
        env.close()


# ---- training --------------------------------------------------------------------------------


def _steps_ran(rows) -> int:
    return next(data["steps"] for kind, data in rows if kind == "summary")


@pytest.mark.parametrize(("env", "method", "trainer"), [("tiago-reach-v1", "ppo", "sb3"),
                                                       ("tiago-reach-v1", "ppo", "batched"),
                                                       ("tiago-shelf-v1", "rrl", "sb3")])
def test_a_mujoco_run_trains(env, method, trainer):
    """Two updates of one episode (a few hundred steps; 2–12 s)."""
    from dataclasses import replace

    from taskexp.jobs.executor import run_job

    base = RunConfig(env, method, 1.0, 0, 500, trainer=trainer, physics="mujoco")
    hp = replace(base.hyperparameters, episodes_per_update=1, batch_size=100, n_epochs=1)
    config = RunConfig(env, method, 1.0, 0, 2 * base.horizon, trainer=trainer, physics="mujoco", eval_episodes=1,
                       curve_episodes=1, hyperparameters=hp)
    rows = run_job(config.to_config())
    assert _steps_ran(rows) == 2 * base.horizon  # two updates of one episode
    assert any(kind == "eval" for kind, _ in rows)


# ---- CLI and reports -------------------------------------------------------------------------


def test_cli_refuses_mujoco_on_planar_reach(cli, tmp_path):
    db = tmp_path / "runs.sqlite"
    code, out, err = cli("train", "--env", "planar-reach", "--physics", "mujoco", "--steps", "300", "--db", db)
    assert code == 2 and not out
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: planar-reach has no physics engine"), err
    assert not db.exists()
    code, _, err = cli("sweep", "--env", "planar-reach", "--physics", "mujoco", "--seeds", "1", "--db", db)
    assert code == 2 and len(err.strip().splitlines()) == 1 and not db.exists()


def test_cli_lists_the_engines(cli):
    for command in ("train", "sweep", "show"):
        code, out, _ = cli(command, "--help")
        assert code == 0 and "--physics" in out and "mujoco" in out
    code, _, _ = cli("train", "--env", "tiago-reach-v1", "--physics", "bullet", "--steps", "1")
    assert code == 2


def test_reports_keep_mujoco_runs_apart():
    from taskexp.reporting.methods import Cell

    pybullet, mujoco = Cell("ppo", 1.0), Cell("ppo", 1.0, physics="mujoco")
    assert pybullet != mujoco
    assert mujoco.label == "PPO [mujoco], Std 1" and mujoco.column == "PPO [mujoco]"
    assert Cell.of("taas", 1.0, physics="mujoco", nsr=50.0).column == "50 % [mujoco]"
    assert pybullet.label == "PPO, Std 1" and pybullet.column == "PPO"
