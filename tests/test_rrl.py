"""Residual RL: the goal-reaching Jacobian controller, the residual environment and policy, the method's options."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from taskexp.agents.config import RunConfig
from taskexp.envs.planar_vec import PlanarReachVecEnv
from taskexp.methods import get_method, parse_methods
from taskexp.methods.residual import ResidualPolicy, ResidualVecEnv
from taskexp.methods.rrl import base_action, task_direction
from taskexp.robots import load


def reference_base_action(robot, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``J_0† d`` per sample from NumPy's SVD (``V_k U_kᵀ``) — independent of the eSVD code."""
    actions = []
    for q_i, goal_i in zip(q, goal, strict=True):
        error = goal_i - robot.fk(q_i)
        d = error if np.linalg.norm(error) <= 1 else error / np.linalg.norm(error)
        u, _, vh = np.linalg.svd(robot.jacobian(q_i))
        actions.append(vh[: robot.m].T @ u.T @ d)
    return np.array(actions)


def inverse_sqrt_form(robot, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``Jᵀ (J Jᵀ)^{-1/2} d`` (spec §0: J_0† = J_0ᵀ = Jᵀ(JJᵀ)^{-1/2}), batched with eigh."""
    jacobian = robot.jacobian(q)
    values, vectors = np.linalg.eigh(jacobian @ jacobian.transpose(0, 2, 1))
    inverse_sqrt = vectors @ (vectors.transpose(0, 2, 1) / np.sqrt(values)[..., None])
    return (jacobian.transpose(0, 2, 1) @ inverse_sqrt @ task_direction(robot.fk(q), goal)[..., None])[..., 0]


@pytest.mark.parametrize("robot_name, scale", [("planar4", 3.0), ("tiago", 0.8)])
def test_base_action_matches_svd_and_inverse_square_root_forms(robot_name, scale, rng):
    robot = load(robot_name)
    q = robot.sample_configurations(rng, 64, 0.8)
    # Goals near and far (d is clipped for the far ones): positions of other configurations, pushed out.
    goal = robot.fk(robot.sample_configurations(rng, 64, 0.8)) * rng.uniform(0.5, scale, (64, 1))
    b = base_action(robot, q, goal)
    assert b.shape == (64, robot.n)
    np.testing.assert_allclose(b, reference_base_action(robot, q, goal), atol=1e-10)
    np.testing.assert_allclose(b, inverse_sqrt_form(robot, q, goal), atol=1e-8)
    direction = task_direction(robot.fk(q), goal)
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), np.linalg.norm(direction, axis=1), atol=1e-10)  # ‖b‖ = ‖d‖
    assert (np.linalg.norm(goal - robot.fk(q), axis=1) > 1).any()  # some directions are clipped
    assert (np.linalg.norm(direction, axis=1) <= 1 + 1e-12).all()


def test_task_direction_is_the_error_clipped_to_length_one():
    position = np.zeros((3, 2))
    target = np.array([[0.3, 0.4], [3.0, 4.0], [0.6, 0.8]])
    np.testing.assert_allclose(task_direction(position, target), [[0.3, 0.4], [0.6, 0.8], [0.6, 0.8]])


def test_base_controller_alone_brings_the_planar_arm_into_reachable_goals(rng):
    """Zero residual: 1,000 random starts and goals uniform over the disc of radius 3.5 (reachable
    with margin); after one episode (300 steps at 10 Hz) at least 99 % end within 0.1 of the goal
    (the goal disc has radius 0.5). Measured: 100 %, the median final distance is ~1e-11."""
    robot = load("planar4")
    count = 1000
    q = rng.uniform(-np.pi, np.pi, (count, robot.n))
    radius, angle = 3.5 * np.sqrt(rng.uniform(size=count)), rng.uniform(-np.pi, np.pi, count)
    goal = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    for _ in range(300):
        q = robot.step(q, base_action(robot, q, goal))
    distance = np.linalg.norm(robot.fk(q) - goal, axis=1)
    assert np.mean(distance <= 0.1) >= 0.99, np.quantile(distance, [0.5, 0.9, 0.99])


def planar_residual_env(copies: int = 4, seed: int = 5) -> ResidualVecEnv:
    venv = PlanarReachVecEnv(copies, seed=seed)
    return ResidualVecEnv(venv, venv.robot, "sincos", targets=ResidualVecEnv.goal_targets)


def test_residual_env_executes_a_plus_b_and_shows_b():
    env = planar_residual_env()
    robot = env.robot
    obs = env.reset()
    goals = np.asarray(env.venv.get_attr("goal"))
    np.testing.assert_array_equal(env.contexts, goals)
    q = env.venv.configurations.copy()
    np.testing.assert_allclose(obs[:, -robot.n:], base_action(robot, q, goals), atol=1e-6)  # observation [obs, b]
    residual = np.random.default_rng(0).normal(0, 3.0, (env.num_envs, robot.n))  # some beyond the limits
    env.step(residual.astype(np.float32))
    executed = np.clip(residual.astype(np.float32) + base_action(robot, q, goals), -np.pi, np.pi)
    np.testing.assert_allclose(env.executed_actions, executed, atol=1e-5)
    expected = np.mod(q + 0.1 * executed + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(env.venv.configurations, expected, atol=1e-5)
    # The residual's box is the action box widened by max |b_i| = 1: SB3's clip of a never changes clip(a + b).
    np.testing.assert_allclose(env.action_space.high, np.pi + 1, rtol=1e-6)


def test_terminal_observation_carries_the_bias_of_the_finished_episode():
    env = planar_residual_env(copies=2)
    env.reset()
    zeros = np.zeros((2, env.robot.n), dtype=np.float32)
    for _ in range(299):
        _, _, dones, _ = env.step(zeros)
        assert not dones.any()
    _, _, dones, infos = env.step(zeros)
    assert dones.all() and env.at_episode_start
    for info, goal in zip(infos, env.contexts, strict=True):
        last = info["terminal_observation"]
        q = np.arctan2(last[:4], last[4:8])[None]
        np.testing.assert_allclose(last[8:], base_action(env.robot, q, goal[None])[0], atol=1e-5)


def test_rrl_reaches_the_goal_with_a_zero_residual_in_the_environment():
    """The wrapper with a zero residual: the base controller alone is rewarded in every one of
    20 planar trials from step ~100 on (Table A.7 goals, uniform over the whole disc of radius 4)."""
    env = planar_residual_env(copies=20, seed=100)
    env.reset()
    rewards = np.zeros(20)
    for _ in range(300):
        _, reward, _, _ = env.step(np.zeros((20, 4), dtype=np.float32))
        rewards += reward
    assert np.mean(rewards >= 100) >= 0.9, rewards


def test_residual_policy_critic_reads_the_environment_observation_only():
    env = planar_residual_env()
    policy = ResidualPolicy(env.observation_space, env.action_space, lambda _: 3e-4, std=1.0)
    obs = torch.as_tensor(env.reset())
    changed = obs.clone()
    changed[:, -4:] += 0.5  # another bias b
    with torch.no_grad():
        assert torch.equal(policy.predict_values(obs), policy.predict_values(changed))
        assert not torch.allclose(policy.get_distribution(obs).distribution.mean,
                                  policy.get_distribution(changed).distribution.mean)
    assert policy.mlp_extractor.value_net[0].in_features == 8  # sin q, cos q
    assert policy.mlp_extractor.policy_net[0].in_features == 12  # sin q, cos q, b


def test_shelf_wrapper_reads_goals_and_joint_angles_of_the_pybullet_copies():
    from taskexp.agents.environments import make_vec_env

    config = RunConfig("tiago-shelf", "rrl", std=1.0, seed=3, steps=1000)
    env = get_method("rrl").wrap_env(make_vec_env("tiago-shelf", 2, seed=3), config)
    obs = env.reset()
    goals = np.asarray(env.venv.get_attr("goal"))
    np.testing.assert_array_equal(env.contexts, goals)
    np.testing.assert_allclose(obs[:, 7:10], goals, atol=1e-6)  # the shelf observes its goal
    np.testing.assert_allclose(obs[:, 10:], base_action(env.robot, obs[:, :7].astype(float), goals), atol=1e-5)
    for _ in range(20):
        obs, _, _, _ = env.step(np.zeros((2, 7), dtype=np.float32))
    before = np.linalg.norm(env.robot.fk(obs[:, :7].astype(float)) - goals, axis=1)
    assert env.observation_space.shape == (17,) and np.isfinite(before).all()
    env.close()


def test_rrl_trains_and_reports_the_executed_action_norm():
    from taskexp.trainers.sb3 import train

    config = RunConfig("planar-reach", "rrl", std=0.5, seed=297, steps=3000, curve_every=1, curve_episodes=10)
    rows = train(config)
    kinds = [kind for kind, _ in rows]
    assert kinds == ["eval", "eval", "curve", "train_curve", "summary"]
    deterministic = next(data for kind, data in rows if kind == "eval" and data["mode"] == "deterministic")
    # The base controller holds the arm in the goal; the action norm is that of u = a + b, not of
    # the near-zero mean residual (|a| ~ 0.1 at the Table A.8 initialisation).
    assert deterministic["success"], deterministic
    assert 0 < deterministic["rms_action_norm"] < 1.1


def test_rrl_options_and_hyperparameters():
    config = RunConfig("tiago-shelf", "rrl", std=1.0, seed=0, steps=1000)
    assert (config.nsr, config.power, config.bias_init) == (None, None, None)
    hp = config.hyperparameters
    assert (hp.clip_range, hp.ent_coef, hp.episodes_per_update, hp.policy_hidden) == (0.2, 0.004, 20, 256)  # Table A.12
    assert [m.name for m in parse_methods("ppo,rrl,tsb,rrl")] == ["ppo", "rrl", "tsb"]
    assert get_method("rrl").describe({}) == "RRL"


@pytest.mark.parametrize("argv, message", [
    (["--method", "rrl", "--nsr", "50"], "error: --nsr does not apply to method rrl (only to taas)"),
    (["--method", "rrl", "--power", "1"], "error: --power does not apply to method rrl (only to taas)"),
    (["--method", "rrl", "--bias-init", "wide"], "error: --bias-init does not apply to method rrl (only to tsb)"),
    (["--method", "tsb", "--nsr", "50"], "error: --nsr does not apply to method tsb (only to taas)"),
    (["--method", "ppo", "--bias-init", "shifted"], "error: --bias-init does not apply to method ppo (only to tsb)"),
    (["--method", "tsb", "--bias-init", "nowhere"], "error: --bias-init must be one of well-informed, shifted, wide"),
    (["--method", "residual"], "error: unknown method 'residual'; choose one of: ppo, taas, rrl, tsb"),
    (["--method", "ppo,rrl"], "error: unknown method 'ppo,rrl'"),
])
def test_train_rejects_methods_and_options_in_one_line(cli, tmp_db, argv, message):
    code, out, err = cli("train", *argv, "--steps", "1000", "--db", tmp_db)
    assert code == 2 and err.startswith(message) and err.count("\n") == 1 and "Traceback" not in out + err, err
