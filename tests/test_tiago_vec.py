"""The natively vectorised TIAGo tasks (issue 9): copy i of a TiagoVecEnv is the single task
environment in a TimeLimit inside a DummyVecEnv (observations, rewards, dones, infos, auto-reset,
terminal_observation, TimeLimit.truncated), the trial semantics of make_vec_env, determinism, the
batched URDF end-effector against PyBullet's, and the simulator's settings validation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from taskexp.agents.environments import make_vec_env
from taskexp.envs.tiago import PhysicsSettings, TiagoReachEnv, TiagoShelfEnv, TiagoVecEnv, tiago_vec_env
from taskexp.errors import TaskexpError

CLASSES = {"reach": TiagoReachEnv, "shelf": TiagoShelfEnv}
#: A short time limit so that a few steps cross an auto-reset.
HORIZON = 6


def reference_vec_env(env_class, seeds, horizon: int) -> DummyVecEnv:
    """The single environments, each in a TimeLimit, reset once with its seed, in a DummyVecEnv."""

    def factory(seed):
        def build():
            env = gym.wrappers.TimeLimit(env_class(), max_episode_steps=horizon)
            env.reset(seed=seed)
            return env

        return build

    return DummyVecEnv([factory(seed) for seed in seeds])


def random_actions(space, steps: int, copies: int, seed: int = 0) -> np.ndarray:
    """Gaussian σ = 1 rad/s actions, some beyond the limits (the env clips them)."""
    return np.random.default_rng(seed).standard_normal((steps, copies, space.shape[0])).astype(np.float32)


@pytest.mark.parametrize("kind, seeds", [("reach", [3, 3, 3]), ("shelf", [5, 6, 7])])
def test_each_copy_equals_the_single_env_in_a_dummy_vec_env(kind, seeds):
    vec = tiago_vec_env(CLASSES[kind], seeds, HORIZON)
    reference = reference_vec_env(CLASSES[kind], seeds, HORIZON)
    obs, expected_obs = vec.reset(), reference.reset()
    np.testing.assert_array_equal(obs, expected_obs)
    assert obs.dtype == np.float32 and obs.shape == (len(seeds), *vec.observation_space.shape)
    for index, info in enumerate(vec.reset_infos):
        assert info.keys() == reference.reset_infos[index].keys()
        np.testing.assert_array_equal(info["q"], reference.reset_infos[index]["q"])
    done_seen = 0
    for actions in random_actions(vec.action_space, 2 * HORIZON + 1, len(seeds)):
        obs, rewards, dones, infos = vec.step(actions)
        expected_obs, expected_rewards, expected_dones, expected_infos = reference.step(actions)
        np.testing.assert_array_equal(obs, expected_obs)
        np.testing.assert_array_equal(rewards, expected_rewards)
        np.testing.assert_array_equal(dones, expected_dones)
        assert rewards.dtype == expected_rewards.dtype and dones.dtype == expected_dones.dtype
        for info, expected in zip(infos, expected_infos, strict=True):
            assert info.keys() == expected.keys()
            assert info["TimeLimit.truncated"] == expected["TimeLimit.truncated"]
            assert info["in_goal"] == expected["in_goal"]
            for key in ("q", "goal", "ee_position"):
                np.testing.assert_array_equal(info[key], expected[key])
            assert info["distance"] == expected["distance"]
            if "terminal_observation" in expected:
                np.testing.assert_array_equal(info["terminal_observation"], expected["terminal_observation"])
        done_seen += int(dones.sum())
    assert done_seen == 2 * len(seeds)  # two time limits crossed by every copy


def test_episode_semantics_of_make_vec_env():
    """Reach: one trial (goal and start) for every copy and every episode; shelf: copy i seeded
    episode_seed + i, a new goal and start every episode."""
    reach = make_vec_env("tiago-reach", 3, seed=4)
    first = reach.reset()
    assert np.all(first == first[0]) and np.all(reach.goals == reach.goals[0])
    goal = reach.goals[0].copy()
    single = TiagoReachEnv()
    single.reset(seed=4)
    np.testing.assert_array_equal(single.reset()[0], first[0])  # the trial of seed 4
    np.testing.assert_array_equal(single.goal, goal)
    reach.close()
    single.close()

    shelf = make_vec_env("tiago-shelf", 3, seed=0, episode_seed=20)
    first = shelf.reset()
    for index in range(3):
        single = TiagoShelfEnv()
        single.reset(seed=20 + index)
        np.testing.assert_array_equal(single.reset()[0], first[index])
        single.close()
    assert len({tuple(goal) for goal in shelf.goals}) == 3
    goals = shelf.goals.copy()
    shelf.reset()
    assert not np.any(np.all(shelf.goals == goals, axis=1))  # every copy drew a new episode
    shelf.close()


def test_auto_reset_restarts_the_reach_trial_and_draws_a_new_shelf_episode():
    reach = tiago_vec_env(TiagoReachEnv, [1, 1], 3)
    start = reach.reset()
    goal = reach.goals.copy()
    for actions in random_actions(reach.action_space, 3, 2):
        obs, _, dones, infos = reach.step(actions)
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    np.testing.assert_array_equal(obs, start)  # the same trial again
    np.testing.assert_array_equal(reach.goals, goal)
    assert not np.array_equal(infos[0]["terminal_observation"], start[0])
    reach.close()

    shelf = tiago_vec_env(TiagoShelfEnv, [1, 2], 3)
    start = shelf.reset()
    goals = shelf.goals.copy()
    for actions in random_actions(shelf.action_space, 3, 2):
        obs, _, dones, infos = shelf.step(actions)
    assert dones.all()
    assert not np.any(np.all(shelf.goals == goals, axis=1)) and not np.any(np.all(obs == start, axis=1))
    np.testing.assert_array_equal(obs[:, 7:], shelf.goals.astype(np.float32))
    shelf.close()


@pytest.mark.parametrize("kind", sorted(CLASSES))
def test_same_seed_same_trajectory(kind):
    runs = []
    for _ in range(2):
        vec = tiago_vec_env(CLASSES[kind], [8, 9], HORIZON)
        observations = [vec.reset()]
        for actions in random_actions(vec.action_space, HORIZON + 2, 2, seed=3):
            observations.append(vec.step(actions)[0])
        runs.append(np.array(observations))
        vec.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_batched_end_effector_agrees_with_pybullet():
    """URDF kinematics (double) against PyBullet's link state (single precision: ~3e-8 m)."""
    vec = tiago_vec_env(TiagoShelfEnv, [0, 1, 2, 3], 50)
    vec.reset()
    for actions in random_actions(vec.action_space, 10, 4):
        infos = vec.step(actions)[3]
    for env, info in zip(vec.envs, infos, strict=True):
        np.testing.assert_allclose(info["ee_position"], env.sim.ee_position(), rtol=0, atol=1e-6)
    vec.close()


def test_vec_env_api_and_errors():
    vec = tiago_vec_env(TiagoReachEnv, [0, 0], HORIZON)
    with pytest.raises(TaskexpError, match="before reset"):
        vec.step(np.zeros((2, 7)))
    vec.reset()
    assert vec.get_attr("robot")[0] is vec.envs[0].robot and vec.env_is_wrapped(gym.Wrapper) == [False, False]
    _, info = vec.env_method("reset", indices=[1], options={"goal": [0.5, -0.2, 0.9]})[0]
    np.testing.assert_array_equal(vec.goals[1], [0.5, -0.2, 0.9])
    assert info["goal"].tolist() == [0.5, -0.2, 0.9]
    with pytest.raises(TaskexpError, match="same settings"):
        TiagoVecEnv([vec.envs[0], TiagoShelfEnv()], HORIZON)
    with pytest.raises(TaskexpError, match="horizon"):
        TiagoVecEnv(vec.envs, 0)
    vec.close()
    assert all(env.sim.client_id is None for env in vec.envs)


def test_ppo_learns_on_the_vec_env():
    from stable_baselines3 import PPO

    from taskexp.taas.policy import UniformInitPolicy

    vec = make_vec_env("tiago-reach", 2, seed=0)
    model = PPO(UniformInitPolicy, vec, n_steps=16, batch_size=16, n_epochs=1, device="cpu", seed=0,
                policy_kwargs=dict(std=1.0))
    model.learn(32)
    assert model.num_timesteps == 32
    vec.close()


@pytest.mark.parametrize("settings, message", [
    (dict(frequency=0.0), "physics frequency"),
    (dict(frequency=float("nan")), "physics frequency"),
    (dict(frequency=100.0, solver_iterations=0), "solver iterations"),
    (dict(frequency=100.0, contact_erp=1.5), "contact ERP"),
    (dict(frequency=100.0, motor_force=-1.0), "motor force"),
    (dict(frequency=100.0, contact_erp=float("nan")), "contact ERP"),
    (dict(frequency=100.0, preset_velocities="yes"), "preset velocities"),
])
def test_physics_settings_are_validated(settings, message):
    with pytest.raises(TaskexpError, match=message):
        PhysicsSettings(**settings)


def test_bad_environment_arguments_raise_taskexp_errors():
    with pytest.raises(TaskexpError, match="no multiple"):
        TiagoReachEnv(physics_frequency=30.0)
    with pytest.raises(TaskexpError, match="render_mode"):
        TiagoReachEnv(render_mode="human")
    env = TiagoReachEnv()
    with pytest.raises(TaskexpError, match="q0"):
        env.reset(seed=0, options={"q0": [0.0, 1.0]})
    with pytest.raises(TaskexpError, match="goal"):
        env.reset(seed=0, options={"goal": [0.0, float("nan"), 1.0]})
    env.close()


@pytest.mark.parametrize("factory", ["tiago", "kuka_iiwa", "franka_panda"])
@pytest.mark.parametrize("shape", [(), (1,), (10,), (3, 4)])
def test_fk_is_the_end_effector_of_the_chain_frames(factory, shape):
    """``UrdfRobot.fk`` (the end-effector-only path the vector environment uses) gives exactly the
    numbers of the full frame propagation, for NumPy (bit for bit) and torch."""
    import torch

    from taskexp.robots import urdf

    robot = getattr(urdf, factory)()
    count = int(np.prod(shape)) if shape else 1
    q = robot.sample_configurations(np.random.default_rng(1), count).reshape(*shape, robot.n)
    np.testing.assert_array_equal(robot.fk(q), robot.frames(q).ee_position)
    tensor = torch.as_tensor(q)
    torch.testing.assert_close(robot.fk(tensor), robot.frames(tensor).ee_position, rtol=0, atol=1e-12)
