"""Planar reaching environment (thesis §4.6, Table A.7): single env, vectorized env, SB3 use."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import taskexp  # noqa: F401  (registers taskexp/PlanarReach-v0)
from taskexp.envs.planar import PlanarReachEnv, sample_goal, wrap_angles
from taskexp.envs.planar_vec import PlanarReachVecEnv, make_planar_vec_env
from taskexp.errors import TaskexpError

GYM_ID = "taskexp/PlanarReach-v0"
HORIZON = 300
# Table A.7 deliberately uses raw velocity limits ±π, so the checkers' advice to normalize the
# action space to [-1, 1] is the one warning we accept.
NORMALIZED_ACTION_ADVICE = r".*(normalized|symmetric).*"


def make_env(**kwargs) -> gym.Env:
    return gym.make(GYM_ID, **kwargs)


def reaching_actions(q: np.ndarray, ee_position: np.ndarray, goal: np.ndarray, robot) -> np.ndarray:
    """A Jacobian pseudo-inverse controller towards the goal (batched), so trajectories earn reward."""
    jacobian = robot.jacobian(q)
    step = np.linalg.pinv(jacobian) @ (goal - ee_position)[..., None]
    return (5.0 * step[..., 0]).astype(np.float32)


# ---- Gymnasium / SB3 API ----------------------------------------------------------------------


def test_registered_env_passes_gymnasium_and_sb3_checkers():
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make_env()
    assert env.spec.max_episode_steps == HORIZON
    assert isinstance(env.unwrapped, PlanarReachEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NORMALIZED_ACTION_ADVICE)
        gymnasium_check_env(env.unwrapped)
        sb3_check_env(env)


def test_spaces_follow_table_a7():
    env = make_env()
    assert env.action_space == gym.spaces.Box(-np.float32(np.pi), np.float32(np.pi), (4,), np.float32)
    assert env.observation_space == gym.spaces.Box(-1.0, 1.0, (8,), np.float32)
    robot = env.unwrapped.robot
    np.testing.assert_array_equal(robot.link_lengths, [1, 1, 1, 1])
    assert robot.control_dt == 0.1 and env.unwrapped.goal_radius == 0.5


def test_observation_is_sin_cos_of_wrapped_joint_angles():
    env = make_env()
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (8,)
    np.testing.assert_array_equal(obs, np.concatenate([np.sin(info["q"]), np.cos(info["q"])]).astype(np.float32))
    assert np.all(info["q"] >= -np.pi) and np.all(info["q"] < np.pi)
    np.testing.assert_allclose(info["ee_position"], env.unwrapped.robot.fk(info["q"]))


def test_step_integrates_clipped_velocities_at_10_hz_and_wraps_angles():
    env = make_env()
    q0 = np.array([3.0, -3.0, 0.5, 0.0])
    env.reset(seed=0, options={"q0": q0})
    action = np.array([np.pi, -10.0, 1.0, 0.0], dtype=np.float32)  # joint 1 is clipped to -π
    _, _, _, _, info = env.step(action)
    expected = q0 + 0.1 * np.array([np.pi, -np.pi, 1.0, 0.0])
    np.testing.assert_allclose(np.sin(info["q"]), np.sin(expected), atol=1e-12)
    np.testing.assert_allclose(np.cos(info["q"]), np.cos(expected), atol=1e-12)
    np.testing.assert_allclose(info["q"], wrap_angles(expected), atol=1e-12)
    assert info["q"][0] < 0 < expected[0] - np.pi  # 3.0 + 0.314 wrapped past π


# ---- reward -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("goal_offset", "expected_reward"),
    [((0.0, 0.0), 1.0), ((0.5 - 1e-9, 0.0), 1.0), ((0.0, -0.5 + 1e-9), 1.0), ((0.5 + 1e-9, 0.0), 0.0),
     ((2.0, 1.0), 0.0)],
)
def test_reward_is_one_exactly_inside_the_goal_disc(goal_offset, expected_reward):
    env = make_env()
    q0 = np.array([0.3, -0.7, 1.1, 0.2])
    ee = env.unwrapped.robot.fk(q0)
    env.reset(seed=0, options={"q0": q0, "goal": ee + np.array(goal_offset)})
    _, reward, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    assert reward == expected_reward
    assert info["in_goal"] == (expected_reward == 1.0)
    assert not terminated and not truncated


def test_reward_uses_the_state_after_the_step():
    env = make_env()
    robot = env.unwrapped.robot
    q0 = np.zeros(4)  # end-effector at (4, 0)
    action = np.array([np.pi, np.pi, np.pi, np.pi], dtype=np.float32)
    goal_after_step = robot.fk(q0 + 0.1 * np.pi)
    assert np.linalg.norm(robot.fk(q0) - goal_after_step) > 0.5
    env.reset(seed=0, options={"q0": q0, "goal": goal_after_step})
    _, reward, _, _, _ = env.step(action)
    assert reward == 1.0
    env.reset(seed=0, options={"q0": q0, "goal": robot.fk(q0)})
    _, reward, _, _, _ = env.step(action)
    assert reward == 0.0


# ---- trial sampling ---------------------------------------------------------------------------


def trials_for_seeds(seeds) -> tuple[np.ndarray, np.ndarray]:
    env = PlanarReachEnv()
    goals, initial_qs = [], []
    for seed in seeds:
        _, info = env.reset(seed=int(seed))
        goals.append(info["goal"])
        initial_qs.append(info["q"])
    return np.array(goals), np.array(initial_qs)


def test_goals_are_uniform_over_the_reachable_disc_and_q0_over_joint_space():
    goals, initial_qs = trials_for_seeds(range(3000))
    radii = np.linalg.norm(goals, axis=1)
    assert radii.max() <= 4.0
    assert stats.kstest(radii, lambda rho: np.clip(rho / 4.0, 0, 1) ** 2).pvalue > 0.01
    angles = np.arctan2(goals[:, 1], goals[:, 0])
    assert stats.kstest(angles, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 0.01
    for joint in range(4):
        assert stats.kstest(initial_qs[:, joint], stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 0.01


def test_radius_test_has_power_against_uniform_radius_sampling():
    """The KS test above would reject the common mistake r = 4·U (denser near the base)."""
    rng = np.random.default_rng(0)
    wrong_radii = 4.0 * rng.uniform(size=3000)
    assert stats.kstest(wrong_radii, lambda rho: np.clip(rho / 4.0, 0, 1) ** 2).pvalue < 1e-6
    right_radii = np.linalg.norm([sample_goal(rng, 4.0) for _ in range(3000)], axis=1)
    assert stats.kstest(right_radii, lambda rho: np.clip(rho / 4.0, 0, 1) ** 2).pvalue > 0.01


def test_reset_without_seed_restarts_the_trial_and_a_new_seed_starts_a_new_one():
    env = make_env()
    obs_first, info_first = env.reset(seed=5)
    for _ in range(17):
        env.step(env.action_space.sample())
    obs_again, info_again = env.reset()
    np.testing.assert_array_equal(obs_again, obs_first)
    np.testing.assert_array_equal(info_again["goal"], info_first["goal"])
    np.testing.assert_array_equal(info_again["q"], info_first["q"])

    _, info_other = env.reset(seed=6)
    assert not np.array_equal(info_other["goal"], info_first["goal"])
    assert not np.array_equal(info_other["q"], info_first["q"])
    _, info_back = env.reset(seed=5)
    np.testing.assert_array_equal(info_back["goal"], info_first["goal"])


def test_trajectories_are_deterministic_under_a_seed():
    actions = np.random.default_rng(1).uniform(-4, 4, size=(50, 4)).astype(np.float32)
    runs = []
    for _ in range(2):
        env = make_env()
        obs, _ = env.reset(seed=42)
        trajectory = [obs]
        for action in actions:
            obs, reward, _, _, _ = env.step(action)
            trajectory.append(np.append(obs, reward))
        runs.append(trajectory)
    for first, second in zip(*runs, strict=True):
        np.testing.assert_array_equal(first, second)


def test_options_and_fixed_trials_override_the_random_draw():
    goal, q0 = np.array([1.0, -2.0]), np.array([0.1, 0.2, 0.3, 0.4])
    env = make_env()
    _, info = env.reset(seed=1, options={"goal": goal, "q0": q0})
    np.testing.assert_array_equal(info["goal"], goal)
    np.testing.assert_array_equal(info["q"], q0)
    _, info = env.reset()  # the override is part of the trial
    np.testing.assert_array_equal(info["goal"], goal)

    _, drawn = PlanarReachEnv().reset(seed=1)
    _, info_new = env.reset(options={"new_trial": True})
    assert not np.array_equal(info_new["goal"], drawn["goal"])  # next draw of the same generator

    fixed = PlanarReachEnv(fixed_goal=goal, fixed_q0=q0)
    for seed in (1, 2):
        _, info = fixed.reset(seed=seed)
        np.testing.assert_array_equal(info["goal"], goal)
        np.testing.assert_array_equal(info["q"], q0)


def test_time_limit_truncates_at_step_300():
    env = make_env()
    env.reset(seed=0)
    for step in range(1, HORIZON + 1):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == HORIZON)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"goal_radius": -0.5},
        {"goal_radius": 0.0},
        {"goal_radius": float("nan")},
        {"link_lengths": []},
        {"link_lengths": [1.0, -1.0]},
        {"link_lengths": "abc"},
        {"action_limit": 0.0},
        {"control_dt": -0.1},
        {"fixed_goal": [1.0]},
        {"fixed_q0": [0.0, 0.0, float("inf"), 0.0]},
        {"render_mode": "human"},
    ],
)
def test_invalid_constructor_arguments_raise_one_line_taskexp_error(kwargs):
    with pytest.raises(TaskexpError) as error:
        PlanarReachEnv(**kwargs)
    assert "\n" not in str(error.value)
    vec_kwargs = {k: v for k, v in kwargs.items() if k != "render_mode"}
    if vec_kwargs:
        with pytest.raises(TaskexpError):
            PlanarReachVecEnv(2, **vec_kwargs)


@pytest.mark.parametrize("kwargs", [{"num_envs": 0}, {"num_envs": 2.5}, {"num_envs": 2, "horizon": 0}])
def test_invalid_vec_env_arguments_raise_taskexp_error(kwargs):
    with pytest.raises(TaskexpError):
        PlanarReachVecEnv(**kwargs)


# ---- vectorized environment -------------------------------------------------------------------


def assert_infos_equal(vec_info: dict, single_info: dict) -> None:
    assert set(vec_info) == set(single_info)
    for key, value in single_info.items():
        np.testing.assert_array_equal(vec_info[key], value, err_msg=key)


@pytest.mark.parametrize("num_envs", [1, 4])
def test_vec_env_equals_single_envs_copy_by_copy_including_auto_reset(num_envs):
    seed = 21
    vec_env = make_planar_vec_env(num_envs, seed)
    reference = DummyVecEnv([make_env for _ in range(num_envs)])
    reference.seed(seed)
    np.testing.assert_array_equal(vec_env.reset(), reference.reset())
    for vec_info, single_info in zip(vec_env.reset_infos, reference.reset_infos, strict=True):
        assert_infos_equal(vec_info, single_info)
    first_trials = np.array(vec_env.get_attr("goal"))

    rng = np.random.default_rng(0)
    infos = vec_env.reset_infos
    total_reward, done_steps = 0.0, []
    for step in range(1, 2 * HORIZON + 8):
        q, ee, goal = (np.array([info[key] for info in infos]) for key in ("q", "ee_position", "goal"))
        actions = reaching_actions(q, ee, goal, vec_env.robot)
        if step % 3 == 0:  # mix in random and out-of-limit actions
            actions = rng.uniform(-5, 5, size=actions.shape).astype(np.float32)
        obs, rewards, dones, infos = vec_env.step(actions)
        ref_obs, ref_rewards, ref_dones, ref_infos = reference.step(actions)
        np.testing.assert_array_equal(obs, ref_obs)
        np.testing.assert_array_equal(rewards, ref_rewards)
        np.testing.assert_array_equal(dones, ref_dones)
        assert rewards.dtype == np.float32 and dones.dtype == bool
        for vec_info, single_info in zip(infos, ref_infos, strict=True):
            assert_infos_equal(vec_info, single_info)
        total_reward += float(rewards.sum())
        if dones.any():
            assert dones.all()  # lock-step
            done_steps.append(step)
            assert all(info["TimeLimit.truncated"] for info in infos)
            assert "terminal_observation" in infos[0]
            for vec_info, single_info in zip(vec_env.reset_infos, reference.reset_infos, strict=True):
                assert_infos_equal(vec_info, single_info)
    assert done_steps == [HORIZON, 2 * HORIZON]
    assert total_reward > 100 * num_envs  # the controller reached the goals, so rewards were compared
    np.testing.assert_array_equal(np.array(vec_env.get_attr("goal")), first_trials)  # same trials after auto-reset


def test_vec_env_new_trial_each_episode_matches_single_env_new_trial_option():
    seed, num_envs = 8, 3
    vec_env = make_planar_vec_env(num_envs, seed, new_trial_each_episode=True, horizon=5)
    singles = [PlanarReachEnv() for _ in range(num_envs)]
    vec_obs = vec_env.reset()
    single_obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(vec_obs, single_obs)
    goals_seen = [np.array(vec_env.get_attr("goal"))]
    actions = np.random.default_rng(2).uniform(-np.pi, np.pi, size=(12, num_envs, 4)).astype(np.float32)
    for step, action in enumerate(actions, start=1):
        vec_obs, vec_rewards, dones, infos = vec_env.step(action)
        for i, env in enumerate(singles):
            obs, reward, _, _, _ = env.step(action[i])
            np.testing.assert_array_equal(vec_rewards[i], reward)
            if step % 5 == 0:
                assert dones[i]
                np.testing.assert_array_equal(infos[i]["terminal_observation"], obs)
                obs, _ = env.reset(options={"new_trial": True})
            np.testing.assert_array_equal(vec_obs[i], obs)
        if step % 5 == 0:
            goals_seen.append(np.array(vec_env.get_attr("goal")))
    assert not np.array_equal(goals_seen[0], goals_seen[1])


def test_vec_env_terminal_observation_is_the_last_observation_before_reset():
    vec_env = make_planar_vec_env(2, 0, horizon=3)
    initial_obs = vec_env.reset()
    action = np.full((2, 4), 1.0, dtype=np.float32)
    for _ in range(2):
        obs, _, dones, _ = vec_env.step(action)
        assert not dones.any()
    expected_last = PlanarReachVecEnv(2, seed=0, horizon=10)
    expected_last.reset()
    for _ in range(3):
        last_obs, *_ = expected_last.step(action)
    obs, _, dones, infos = vec_env.step(action)
    assert dones.all()
    np.testing.assert_array_equal(obs, initial_obs)  # the reset observation of the same trial
    np.testing.assert_array_equal(np.array([info["terminal_observation"] for info in infos]), last_obs)


def test_vec_env_seed_options_and_attribute_api():
    vec_env = PlanarReachVecEnv(3)
    assert vec_env.seed(100) == [100, 101, 102]
    vec_env.reset()
    for i, goal in enumerate(vec_env.get_attr("goal")):
        _, info = PlanarReachEnv().reset(seed=100 + i)
        np.testing.assert_array_equal(goal, info["goal"])
    goals = np.array(vec_env.get_attr("goal"))
    vec_env.reset()  # no pending seed: same trials
    np.testing.assert_array_equal(np.array(vec_env.get_attr("goal")), goals)

    vec_env.set_options({"goal": [0.5, 0.5]})
    vec_env.reset()
    np.testing.assert_array_equal(np.array(vec_env.get_attr("goal")), [[0.5, 0.5]] * 3)

    vec_env.set_attr("goal", [1.0, 2.0], indices=1)
    np.testing.assert_array_equal(vec_env.get_attr("goal", indices=[1])[0], [1.0, 2.0])
    assert vec_env.get_attr("goal_radius") == [0.5, 0.5, 0.5]
    assert vec_env.has_attr("robot") and not vec_env.has_attr("no_such_attribute")
    with pytest.raises(TaskexpError):
        vec_env.set_attr("goal_radius", 1.0, indices=0)
    _, info = vec_env.env_method("reset", indices=[2], seed=7)[0]
    _, expected = PlanarReachEnv().reset(seed=7)
    np.testing.assert_array_equal(info["goal"], expected["goal"])
    assert vec_env.env_is_wrapped(gym.Wrapper) == [False, False, False]
    with pytest.raises(TaskexpError):
        vec_env.env_method("no_such_method")
    with pytest.raises(TaskexpError):
        PlanarReachVecEnv(2).step(np.zeros((2, 4)))  # step before reset


def test_ppo_rollout_is_exactly_ten_full_episodes():
    """Table A.8: 10 lock-step copies × n_steps=300 → every PPO update sees 10 complete episodes."""
    from stable_baselines3 import PPO

    vec_env = VecMonitor(make_planar_vec_env(10, seed=0))
    model = PPO("MlpPolicy", vec_env, n_steps=300, batch_size=300, n_epochs=1, seed=0, device="cpu")
    model.learn(3000)
    assert model.num_timesteps == 3000
    episodes = list(model.ep_info_buffer)
    assert len(episodes) == 10 and all(episode["l"] == HORIZON for episode in episodes)
    assert all(0 <= episode["r"] <= HORIZON for episode in episodes)
