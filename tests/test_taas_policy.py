"""TAASPolicy and UniformInitPolicy with stable-baselines3 PPO (thesis §4.5, Table A.8)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import ConstantSchedule
from torch import nn

from taskexp.exploration.noise import nsr_standard_deviations
from taskexp.robots import load
from taskexp.robots.planar import PlanarArm
from taskexp.taas import TAASPolicy, TaskSpaceGaussian, UniformInitPolicy, joint_angles

LR = ConstantSchedule(3e-4)
OBS_SPACE = gym.spaces.Box(-1.0, 1.0, (8,), np.float32)
ACT_SPACE = gym.spaces.Box(-np.float32(np.pi), np.float32(np.pi), (4,), np.float32)


class _MiniPlanarReach(gym.Env):
    """Fallback planar reaching env (obs = [sin q, cos q]) if taskexp.envs.planar is missing."""

    def __init__(self, horizon: int = 50):
        self.robot, self.horizon = PlanarArm(), horizon
        self.observation_space, self.action_space = OBS_SPACE, ACT_SPACE
        self.goal, self.q, self.t = np.array([2.0, 1.0]), np.zeros(4), 0

    def _obs(self):
        return np.concatenate([np.sin(self.q), np.cos(self.q)]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.q, self.t = self.np_random.uniform(-np.pi, np.pi, 4), 0
        return self._obs(), {}

    def step(self, action):
        self.q, self.t = self.robot.step(self.q, np.asarray(action, dtype=float)), self.t + 1
        reward = float(np.linalg.norm(self.robot.fk(self.q) - self.goal) <= 0.5)
        return self._obs(), reward, False, self.t >= self.horizon, {}


def make_env() -> gym.Env:
    try:
        import taskexp  # noqa: F401  (registers taskexp/PlanarReach-v0)
        from taskexp.envs.planar import PlanarReachEnv  # noqa: F401
    except ImportError:  # pragma: no cover - before the planar env lands
        return _MiniPlanarReach()
    return gym.make("taskexp/PlanarReach-v0", max_episode_steps=50)


def planar_observations(count: int, seed: int = 0) -> tuple[torch.Tensor, np.ndarray]:
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, size=(count, 4))
    return torch.as_tensor(np.concatenate([np.sin(q), np.cos(q)], -1), dtype=torch.float32), q


def taas(**kwargs) -> TAASPolicy:
    return TAASPolicy(OBS_SPACE, ACT_SPACE, LR, **kwargs)


def copy_to_stock(policy: TAASPolicy, log_std: float) -> ActorCriticPolicy:
    """SB3's stock policy with the TAAS policy's networks and ``log_std`` on every joint."""
    stock = ActorCriticPolicy(OBS_SPACE, ACT_SPACE, LR, net_arch=policy.net_arch, activation_fn=nn.ReLU)
    for name in ("mlp_extractor", "action_net", "value_net"):
        getattr(stock, name).load_state_dict(getattr(policy, name).state_dict())
    with torch.no_grad():
        stock.log_std.fill_(log_std)
    return stock


# ---- building, initialisation ---------------------------------------------------------------


@pytest.mark.parametrize("nsr", [0.0, 50.0, 100.0])
def test_builds_with_ppo_and_initialises_log_stds_with_eq_4_5(nsr):
    model = PPO(TAASPolicy, make_env(), n_steps=32, batch_size=32, seed=0,
                policy_kwargs=dict(robot="planar4", observation="sincos", std=0.7, nsr=nsr, power=0.0))
    policy = model.policy
    assert isinstance(policy, TAASPolicy) and isinstance(policy, ActorCriticPolicy)
    task_std, null_std = nsr_standard_deviations(4, 2, 0.7, nsr)
    torch.testing.assert_close(policy.task_std, torch.full((2,), task_std))
    if nsr == 100.0:
        assert policy.null_log_std is None and policy.null_std is None
    else:
        assert policy.null_std.shape == () and policy.null_std.item() == pytest.approx(null_std)
    optimised = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert {id(p) for p in policy.parameters()} == optimised  # log stds included
    assert not hasattr(policy, "log_std")


@pytest.mark.parametrize("policy_class", [TAASPolicy, UniformInitPolicy])
def test_table_a8_network_and_uniform_initialisation(policy_class):
    torch.manual_seed(0)
    policy = policy_class(OBS_SPACE, ACT_SPACE, LR, std=1.0)
    assert policy.net_arch == {"pi": [64], "vf": [64]} and policy.activation_fn is nn.ReLU
    assert not policy.ortho_init
    linears = [module for module in policy.modules() if isinstance(module, nn.Linear)]
    assert len(linears) == 4  # hidden pi, hidden vf, action_net, value_net
    for module in linears:
        assert module.weight.abs().max() <= 0.1
        assert module.weight.abs().max() > 0.09  # uniform over the whole range, not SB3's init
        assert module.bias.abs().max() <= 0.1
    assert torch.count_nonzero(policy.action_net.bias) == 0
    assert torch.count_nonzero(policy.value_net.bias) > 0
    assert policy.action_net.weight.std().item() == pytest.approx(0.1 / math.sqrt(3), rel=0.15)


def test_uniform_init_policy_is_stock_gaussian_with_log_std_from_std():
    policy = UniformInitPolicy(OBS_SPACE, ACT_SPACE, LR, std=0.5)
    torch.testing.assert_close(policy.log_std, torch.full((4,), math.log(0.5)))
    obs, _ = planar_observations(8)
    stock = copy_to_stock(policy, math.log(0.5))
    actions = torch.randn(8, 4)
    for ours, theirs in zip(policy.evaluate_actions(obs, actions), stock.evaluate_actions(obs, actions), strict=True):
        torch.testing.assert_close(ours, theirs)


def test_init_uniform_none_keeps_sb3_orthogonal_init():
    torch.manual_seed(0)
    for policy in (taas(init_uniform=None), UniformInitPolicy(OBS_SPACE, ACT_SPACE, LR, init_uniform=None)):
        assert policy.ortho_init
        assert policy.action_net.weight.abs().max() < 0.05  # orthogonal with gain 0.01
        assert torch.count_nonzero(policy.action_net.bias) == 0


# ---- one code path for rollout and update ---------------------------------------------------


@pytest.mark.parametrize("nsr,power", [(0.0, 0.0), (50.0, 0.0), (50.0, -1.0), (100.0, 1.0)])
def test_forward_evaluate_actions_get_distribution_and_predict_agree(nsr, power):
    torch.manual_seed(1)
    policy = taas(std=1.0, nsr=nsr, power=power)
    obs, _ = planar_observations(32)
    with torch.no_grad():
        actions, values, log_prob = policy(obs)
        values_eval, log_prob_eval, entropy = policy.evaluate_actions(obs, actions)
        distribution = policy.get_distribution(obs)
        mean = distribution.mode()
        assert isinstance(distribution, TaskSpaceGaussian)
        torch.testing.assert_close(log_prob_eval, log_prob)
        torch.testing.assert_close(values_eval, values)
        torch.testing.assert_close(distribution.log_prob(actions), log_prob)
        torch.testing.assert_close(distribution.entropy(), entropy)
        assert actions.shape == (32, 4) and log_prob.shape == (32,) and entropy.shape == (32,)
        torch.testing.assert_close(policy._predict(obs, deterministic=True), mean)
        torch.testing.assert_close(policy(obs, deterministic=True)[0], mean)
        torch.testing.assert_close(mean, policy.action_net(policy.mlp_extractor.forward_actor(obs)))
    assert not torch.allclose(policy._predict(obs), mean)
    predicted, _ = policy.predict(obs[0].numpy(), deterministic=True)
    np.testing.assert_allclose(predicted, np.clip(mean[0].numpy(), -np.pi, np.pi), rtol=1e-6)


def test_jacobian_is_taken_at_the_mean_step_without_gradient():
    policy = taas(nsr=50.0)
    obs, q = planar_observations(16, seed=4)
    mean = 5 * torch.randn(16, 4, requires_grad=True)  # some beyond the ±π action limits
    jacobian = policy.jacobian_at_mean(obs, mean)
    robot = load("planar4")
    expected = robot.jacobian(q + robot.control_dt * np.clip(mean.detach().numpy(), -np.pi, np.pi))
    np.testing.assert_allclose(jacobian.numpy(), expected, atol=1e-6)
    assert jacobian.dtype == torch.float64 and not jacobian.requires_grad
    np.testing.assert_allclose(joint_angles(obs, 4, "sincos").numpy(), q, atol=1e-6)


@pytest.mark.parametrize("nsr,power", [(50.0, -1.0), (90.0, 1.0), (100.0, 0.5)])
def test_policy_distribution_is_taas_at_the_mean_step(nsr, power):
    """End to end: log π(u|s) of the policy = §4.5 density at J(q + Δt μ_u) with p and the stds."""
    torch.manual_seed(5)
    policy = taas(std=0.9, nsr=nsr, power=power)
    obs, q = planar_observations(16, seed=5)
    with torch.no_grad():
        actions, _, log_prob = policy(obs)
        mean = policy.get_distribution(obs).mode()
    robot = load("planar4")
    jacobian = torch.as_tensor(robot.jacobian(q + robot.control_dt * mean.double().numpy()))
    task_std, null_std = nsr_standard_deviations(4, 2, 0.9, nsr)
    expected = TaskSpaceGaussian(mean.double(), jacobian, torch.full((2,), task_std, dtype=torch.float64),
                                 None if nsr == 100.0 else torch.tensor(null_std, dtype=torch.float64), power)
    torch.testing.assert_close(log_prob.double(), expected.log_prob(actions.double()), rtol=1e-4, atol=1e-4)


def test_angle_observations_and_robot_instances():
    robot = PlanarArm(link_lengths=(1.0, 0.5, 0.5))
    space = gym.spaces.Box(-np.pi, np.pi, (3,), np.float32)
    policy = TAASPolicy(space, gym.spaces.Box(-np.pi, np.pi, (3,), np.float32), LR, robot=robot, observation="angles")
    q = torch.tensor([[0.1, -0.4, 1.2]])
    torch.testing.assert_close(joint_angles(q, 3, "angles"), q)
    with torch.no_grad():
        mean = policy.get_distribution(q).mode()
    expected = robot.jacobian(robot.step(q.double().numpy(), mean.double().numpy()))
    np.testing.assert_allclose(policy.jacobian_at_mean(q, mean).numpy(), expected)
    from taskexp.errors import TaskexpError

    with pytest.raises(TaskexpError, match="Box action space"):
        TAASPolicy(OBS_SPACE, space, LR)  # planar4 has 4 joints
    with pytest.raises(TaskexpError, match="observation"):
        TAASPolicy(space, gym.spaces.Box(-np.pi, np.pi, (3,), np.float32), LR, robot=robot)  # sincos needs 6


# ---- NSR 0 %, p = 0 is SB3's stock diagonal-Gaussian policy ----------------------------------


def test_zero_nsr_power_zero_equals_stock_policy_before_and_after_parameter_changes():
    torch.manual_seed(2)
    policy = taas(std=0.8, nsr=0.0, power=0.0)
    torch.testing.assert_close(policy.null_log_std.expand(2), policy.task_log_std)
    stock = copy_to_stock(policy, math.log(0.8))
    obs, _ = planar_observations(64, seed=2)
    with torch.no_grad():
        actions = policy(obs)[0]

    def check():
        ours, theirs = policy.evaluate_actions(obs, actions), stock.evaluate_actions(obs, actions)
        for a, b in zip(ours, theirs, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
        return ours, theirs

    check()
    with torch.no_grad():  # change the parameters equally: networks and every log std
        for module in ("mlp_extractor", "action_net", "value_net"):
            pairs = zip(getattr(policy, module).parameters(), getattr(stock, module).parameters(), strict=True)
            for ours, theirs in pairs:
                ours.add_(0.05 * torch.randn_like(ours))
                theirs.copy_(ours)
        policy.task_log_std.fill_(math.log(1.7))
        policy.null_log_std.fill_(math.log(1.7))
        stock.log_std.fill_(math.log(1.7))
    (_, log_prob, entropy), (_, stock_log_prob, stock_entropy) = check()
    # Identical gradients too, so PPO updates the two policies identically.
    (log_prob.mean() + entropy.mean()).backward()
    (stock_log_prob.mean() + stock_entropy.mean()).backward()
    torch.testing.assert_close(policy.action_net.weight.grad, stock.action_net.weight.grad, rtol=1e-4, atol=1e-5)
    # d/dc at log σ_v,i = log σ₀ = c (the scalar σ₀ already covers all n − m null dimensions):
    total = policy.task_log_std.grad.sum() + policy.null_log_std.grad
    torch.testing.assert_close(total, stock.log_std.grad.sum(), rtol=1e-4, atol=1e-5)


def test_nsr_changes_the_distribution():
    torch.manual_seed(3)
    zero, half = taas(nsr=0.0), taas(nsr=50.0)
    half.load_state_dict({**zero.state_dict(), "task_log_std": half.task_log_std, "null_log_std": half.null_log_std})
    obs, _ = planar_observations(16)
    with torch.no_grad():
        actions = zero(obs)[0]
        assert not torch.allclose(zero.evaluate_actions(obs, actions)[1], half.evaluate_actions(obs, actions)[1])
        # eq. 4.5 keeps E‖u − μ‖² = n σ_old² for p = 0 (trace of Σ_u).
        trace = half.get_distribution(obs).covariance_matrix.diagonal(dim1=-2, dim2=-1).sum(-1)
        torch.testing.assert_close(trace, torch.full((16,), 4.0), rtol=1e-5, atol=1e-5)


# ---- PPO training ---------------------------------------------------------------------------


@pytest.mark.parametrize("power", [-1.0, 0.0, 1.0])
@pytest.mark.parametrize("nsr", [0.0, 50.0, 90.0, 100.0])
def test_ppo_updates_stay_finite(nsr, power):
    model = PPO(TAASPolicy, make_env(), n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu",
                policy_kwargs=dict(robot="planar4", observation="sincos", std=1.0, nsr=nsr, power=power))
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=128)
    after = list(model.policy.parameters())
    assert all(torch.isfinite(p).all() for p in after)
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))
    assert np.isfinite(model.logger.name_to_value["train/loss"])
    assert model.logger.name_to_value["train/approx_kl"] < 0.5


def test_ppo_baseline_with_uniform_init_policy_and_save_load(tmp_path):
    model = PPO(UniformInitPolicy, make_env(), n_steps=32, batch_size=32, n_epochs=1, seed=0,
                policy_kwargs=dict(std=1.0))
    model.learn(total_timesteps=32)
    taas_model = PPO(TAASPolicy, make_env(), n_steps=32, batch_size=32, n_epochs=1, seed=0,
                     policy_kwargs=dict(robot="planar4", std=1.0, nsr=50.0, power=0.5))
    taas_model.learn(total_timesteps=32)
    taas_model.save(tmp_path / "taas.zip")
    loaded = PPO.load(tmp_path / "taas.zip", device="cpu")
    assert isinstance(loaded.policy, TAASPolicy) and loaded.policy.power == 0.5 and loaded.policy.nsr == 50.0
    obs, _ = planar_observations(4)
    np.testing.assert_allclose(loaded.predict(obs.numpy(), deterministic=True)[0],
                               taas_model.predict(obs.numpy(), deterministic=True)[0])
