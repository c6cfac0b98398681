"""The batched PPO trainer (issue 11): faithful to SB3, independent agents, grouping, rows.

References: Stable-Baselines3's ``PPO.train()`` and ``RolloutBuffer`` (same weights, same data,
same minibatch order), LAPACK's SVD, the NumPy planar and URDF kinematics, ``make_vec_env`` (the
environments of one SB3 run) and the SB3 trainer's rows. Planar reaching and both TIAGo tasks.
"""

from __future__ import annotations

import math
from typing import Any
from dataclasses import replace

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.logger import Logger

from rollout_data import fill_rollout_buffer

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import make_vec_env
from taskexp.envs import ENVIRONMENTS, get_env_spec
from taskexp.errors import TaskexpError
from taskexp.hyperparameters import PPOHyperparameters
from taskexp.kinematics.batch_last import ChainJacobian, jacobi_esvd
from taskexp.kinematics.jacobian_methods import esvd
from taskexp.kinematics.two_row_svd import two_row_esvd
from taskexp.methods import get_method
from taskexp.methods.ppo_objective import ppo_loss
from taskexp.robots.planar import PlanarArm
from taskexp.robots.urdf import franka_panda, kuka_iiwa, tiago
from taskexp.taas.distribution import TaskSpaceGaussian
from taskexp.trainers import BATCHED_ENVS, EVAL_SEED_OFFSET, train
from taskexp.trainers.batched import (
    GROUP_SIZE,
    Batch,
    BiasEpisodes,
    BatchedPPO,
    get_group_env,
    group_key,
    group_size,
    make_optimizer,
    plan_groups,
    ppo_update,
    returns_and_advantages,
    train_group,
    tune_malloc,
)

EASY_SEED = 297  # tests/test_training.py: a trial that starts close to the goal
#: Small updates for the tests that train: 2 copies, 3 epochs of 6 minibatches.
SMALL = PPOHyperparameters(episodes_per_update=2, n_epochs=3, batch_size=100)


#: TIAGo tests: 2 copies per agent, 2 epochs of 10 minibatches of the 1,000 samples of a 500-step rollout.
def tiago_hyperparameters(env: str, **changes) -> PPOHyperparameters:
    """The task's hyperparameters (policy width, entropy coefficient) with small updates."""
    return replace(get_env_spec(env).hyperparameters, **{"episodes_per_update": 2, "n_epochs": 2, "batch_size": 100,
                                                         **changes})


def run_config(method: str, seed: int = 0, std: float = 0.7, steps: int = 3_000, env: str = "planar-reach",
               **kwargs) -> RunConfig:
    options = {"nsr": kwargs.pop("nsr", 50.0)} if method == "taas" else {}
    return RunConfig(env, method, std=std, seed=seed, steps=steps, trainer=kwargs.pop("trainer", "batched"),
                     **options, **kwargs)


# ---- closed-form eSVD, sampling from given noise, torch kinematics ---------------------------------


def planar_jacobians(count: int, seed: int = 0) -> torch.Tensor:
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, 4))
    q[:3, 1:] = [[0.0, 0.0, 0.0], [np.pi, 0.0, 0.0], [1e-9, -1e-9, 1e-9]]  # singular and nearly singular arms
    return torch.as_tensor(PlanarArm().jacobian(q))


def test_two_row_esvd_is_an_esvd_with_lapacks_singular_values_and_subspaces():
    jacobian = torch.cat([planar_jacobians(500), torch.randn(200, 2, 4, dtype=torch.float64),
                          torch.randn(50, 2, 2, dtype=torch.float64).repeat(1, 1, 2)])  # rank ≤ 2 with equal columns
    left, singular_values, right = two_row_esvd(jacobian)
    lapack_left, lapack_singular_values, lapack_right = esvd(jacobian)
    assert lapack_singular_values[:3, 1].max() <= 1e-6  # the test set has singular arms (floored)
    assert torch.allclose(singular_values, lapack_singular_values, atol=1e-12)
    assert torch.allclose(left.mT @ left, torch.eye(2, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(right.mT @ right, torch.eye(4, dtype=torch.float64), atol=1e-12)
    # J = U S V_kᵀ up to the singular-value floor, and V's last columns span the null space.
    reconstructed = (left * singular_values.unsqueeze(-2)) @ right[..., :2].mT
    assert torch.allclose(reconstructed, jacobian, atol=2e-6)
    assert (jacobian @ right[..., 2:]).abs().max() < 1e-12
    # Where s₂ > 0 the row-space projector is unique: LAPACK's and ours agree.
    regular = lapack_singular_values[:, 1] > 1e-3
    projector = right[regular, :, :2] @ right[regular, :, :2].mT
    assert torch.allclose(projector, lapack_right[regular, :, :2] @ lapack_right[regular, :, :2].mT, atol=1e-10)
    # Singular vectors agree up to sign (U is a rotation here; LAPACK's may be a reflection).
    assert torch.allclose((left * lapack_left).sum(-2).abs()[regular], torch.ones(int(regular.sum()), 2,
                                                                                  dtype=torch.float64), atol=1e-9)


def tiago_jacobians(count: int, seed: int = 0) -> torch.Tensor:
    """Rank-deficient and nearly rank-deficient 3 × 7 matrices (6), then TIAGo Jacobians at random configurations."""
    rng = np.random.default_rng(seed)
    robot = tiago()
    jacobian = torch.as_tensor(robot.jacobian(robot.sample_configurations(rng, count, 1.0)))
    low_rank = [torch.as_tensor(rng.normal(size=(3, r)) @ rng.normal(size=(r, 7))) for r in (2, 2, 1)]
    nearly = low_rank[0] + 1e-9 * torch.as_tensor(rng.normal(size=(3, 7)))
    return torch.cat([torch.stack([*low_rank, nearly, torch.zeros(3, 7, dtype=torch.float64), low_rank[2]]), jacobian])


@pytest.mark.parametrize("shape", [(3, 7), (2, 4), (3, 3), (4, 6)])
def test_jacobi_esvd_is_an_esvd_with_lapacks_singular_values_and_subspaces(shape):
    m, n = shape
    rng = np.random.default_rng(11)
    jacobian = tiago_jacobians(400) if shape == (3, 7) else torch.as_tensor(rng.normal(size=(300, m, n)))
    if shape != (3, 7):  # rank-deficient members: two equal rows, a zero matrix
        jacobian[0, 1], jacobian[1] = jacobian[0, 0], 0.0
    left, singular_values, right = jacobi_esvd(jacobian.view(-1, 2, m, n))  # any leading batch shape
    left, singular_values, right = left.reshape(-1, m, m), singular_values.reshape(-1, m), right.reshape(-1, n, n)
    lapack_left, lapack_singular_values, lapack_right = esvd(jacobian)
    assert (lapack_singular_values[:, -1] <= 1e-6).sum() >= 2  # the test set has rank-deficient matrices (floored)
    assert torch.allclose(singular_values, lapack_singular_values, atol=1e-12, rtol=1e-10)
    assert torch.allclose(left.mT @ left, torch.eye(m, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(right.mT @ right, torch.eye(n, dtype=torch.float64), atol=1e-12)
    # J = U S V_kᵀ up to the singular-value floor, and V's last columns span the null space.
    reconstructed = (left * singular_values.unsqueeze(-2)) @ right[..., :m].mT
    assert torch.allclose(reconstructed, jacobian, atol=2e-6)
    if n > m:
        assert (jacobian @ right[..., m:]).abs().max() < 1e-12
    # Where the smallest singular value is clear of 0 the row-space projector is unique: LAPACK's and ours agree;
    # where the singular values are also well apart, so are the singular vectors (up to sign).
    regular = lapack_singular_values[:, -1] > 1e-3
    projector = right[regular, :, :m] @ right[regular, :, :m].mT
    assert torch.allclose(projector, lapack_right[regular, :, :m] @ lapack_right[regular, :, :m].mT, atol=1e-10)
    gaps = (lapack_singular_values[:, :-1] - lapack_singular_values[:, 1:]).min(-1).values
    apart = regular & (gaps > 1e-2)
    assert int(apart.sum()) > 100
    assert torch.allclose((left * lapack_left).sum(-2).abs()[apart], torch.ones(int(apart.sum()), m,
                                                                               dtype=torch.float64), atol=1e-9)


def test_jacobi_esvd_with_float32_results_is_orthonormal_in_float32():
    jacobian = tiago_jacobians(200, seed=3)
    left, singular_values, right = jacobi_esvd(jacobian, dtype=torch.float32)
    assert left.dtype == singular_values.dtype == right.dtype == torch.float32
    assert torch.allclose(right.mT @ right, torch.eye(7), atol=2e-6)
    assert torch.allclose(singular_values.double(), esvd(jacobian)[1], atol=1e-7, rtol=1e-6)
    assert (jacobian.float() @ right[..., 3:]).abs().max() < 2e-6


@pytest.mark.parametrize("power", [0.0, -1.0, 1.0])
@pytest.mark.parametrize("decomposition", ["two_row_esvd", "jacobi_esvd"])
def test_task_space_gaussian_is_the_same_distribution_with_our_esvds(decomposition, power):
    if decomposition == "two_row_esvd":
        jacobian, decompose, task_std = planar_jacobians(300, seed=1)[3:], two_row_esvd, [0.4, 0.3]
    else:
        jacobian, decompose, task_std = tiago_jacobians(300, seed=1)[6:], jacobi_esvd, [0.4, 0.3, 0.5]
    n = jacobian.shape[-1]
    mean = torch.randn(len(jacobian), n, dtype=torch.float64)
    actions = mean + torch.randn(len(jacobian), n, dtype=torch.float64)
    arguments = (mean, jacobian, torch.tensor(task_std, dtype=torch.float64), 0.2, power)
    lapack, ours = TaskSpaceGaussian(*arguments), TaskSpaceGaussian(*arguments, decomposition=decompose)
    assert torch.allclose(ours.log_prob(actions), lapack.log_prob(actions), atol=1e-9)
    assert torch.allclose(ours.entropy(), lapack.entropy(), atol=1e-9)
    assert torch.allclose(ours.covariance_matrix, lapack.covariance_matrix, atol=1e-9)


def test_chain_jacobian_matches_the_urdf_kinematics():
    for robot in (tiago(), kuka_iiwa(), franka_panda()):
        q = robot.sample_configurations(np.random.default_rng(5), 60, 1.0).reshape(3, 20, 7)
        jacobian = ChainJacobian(robot.chain)(torch.from_numpy(q))
        assert jacobian.shape == (3, 20, 3, 7)
        assert np.allclose(jacobian.numpy(), robot.jacobian(q), atol=1e-13), robot.name


def test_transform_of_standard_normal_draws_is_rsample():
    jacobian = planar_jacobians(64, seed=2)
    distribution = TaskSpaceGaussian(torch.randn(64, 4, dtype=torch.float64), jacobian, 0.5, 0.3)
    torch.manual_seed(7)
    sample = distribution.rsample()
    torch.manual_seed(7)
    task_noise, null_noise = torch.randn(64, 2, dtype=torch.float64), torch.randn(64, 2, dtype=torch.float64)
    assert torch.equal(distribution.transform(task_noise, null_noise), sample)


def test_planar_kinematics_on_torch_tensors_match_numpy():
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (5, 7, 4))
    arm = PlanarArm()
    assert np.allclose(arm.jacobian(torch.from_numpy(q)).numpy(), arm.jacobian(q), atol=1e-14)
    assert np.allclose(arm.fk(torch.from_numpy(q)).numpy(), arm.fk(q), atol=1e-14)


# ---- GAE and time-limit bootstrapping -------------------------------------------------------------


def test_returns_and_advantages_match_sb3_rollout_buffer():
    rng = np.random.default_rng(4)
    steps, envs = 17, 6
    env = make_vec_env("planar-reach", envs, seed=0)
    buffer = RolloutBuffer(steps, env.observation_space, env.action_space, "cpu", gae_lambda=0.98, gamma=0.99,
                           n_envs=envs)
    rewards = rng.normal(size=(steps, envs)).astype(np.float32)
    values = rng.normal(size=(steps, envs)).astype(np.float32)
    starts = (rng.uniform(size=(steps, envs)) < 0.2).astype(np.float32)
    for t in range(steps):
        buffer.add(np.zeros((envs, 8), np.float32), np.zeros((envs, 4), np.float32), rewards[t], starts[t],
                   torch.from_numpy(values[t]), torch.zeros(envs))
    last_values, last_dones = rng.normal(size=envs).astype(np.float32), rng.uniform(size=envs) < 0.5
    buffer.compute_returns_and_advantage(torch.from_numpy(last_values), last_dones)
    advantages, returns = returns_and_advantages(
        torch.from_numpy(rewards), torch.from_numpy(values), torch.from_numpy(starts), torch.from_numpy(last_values),
        torch.from_numpy(last_dones.astype(np.float32)), 0.99, 0.98)
    # tolerance stays (vs SB3): its NumPy loop and our torch one need not round float32 alike (equal today)
    assert np.allclose(advantages.numpy(), buffer.advantages, atol=1e-6)
    assert np.allclose(returns.numpy(), buffer.returns, atol=1e-6)


def test_truncated_last_step_bootstraps_with_the_value_of_the_terminal_observation():
    group = BatchedPPO([run_config("ppo", seed=0), run_config("ppo", seed=1)])
    rollout = group.collect_rollout()
    env_rewards = torch.from_numpy(rollout.env_rewards)
    assert torch.equal(rollout.rewards[:-1], env_rewards[:-1])  # no time limit before the horizon
    assert bool(rollout.last_dones.all()) and bool(rollout.episode_starts[1:].eq(0).all())
    # The terminal observation, rebuilt from the last observation and action: q ← q + Δt·clip(u).
    obs, actions = rollout.obs[-1].double(), rollout.actions[-1].double()
    q = torch.atan2(obs[..., :4], obs[..., 4:]) + 0.1 * actions.clamp(-math.pi, math.pi)
    terminal = torch.cat([torch.sin(q), torch.cos(q)], -1).float()
    with torch.no_grad():
        expected = env_rewards[-1] + 0.99 * group.policy.values(terminal)
    assert torch.allclose(rollout.rewards[-1], expected, atol=1e-5)


# ---- the shared PPO loss ---------------------------------------------------------------------------


def _loss_inputs(agents: int, samples: int, seed: int = 0) -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    draw = lambda: torch.randn(agents, samples, generator=generator, dtype=torch.float64)  # noqa: E731
    return dict(log_prob=(0.3 * draw()).requires_grad_(), old_log_prob=0.3 * draw(), advantages=draw(),
                values=draw().requires_grad_(), returns=draw(), entropy=draw().requires_grad_())


@pytest.mark.parametrize("ent_coef", [0.0, 0.004])
def test_ppo_loss_of_each_agent_is_sb3s_loss_of_its_minibatch(ent_coef):
    """SB3's ``PPO.train`` written out per agent (normalised advantages, ``F.mse_loss``, its order of terms):
    the batched loss ``(S,)`` is each agent's, and so are the gradients of the summed loss."""
    inputs = _loss_inputs(agents=3, samples=50)
    terms = ppo_loss(clip_range=0.2, vf_coef=0.5, ent_coef=ent_coef, **inputs)
    assert terms.loss.shape == (3,)
    terms.loss.sum().backward()
    for s in range(3):
        agent = {name: tensor[s].detach().clone().requires_grad_(tensor.requires_grad)
                 for name, tensor in inputs.items()}
        advantages = (agent["advantages"] - agent["advantages"].mean()) / (agent["advantages"].std() + 1e-8)
        ratio = torch.exp(agent["log_prob"] - agent["old_log_prob"])
        policy_loss = -torch.min(advantages * ratio, advantages * torch.clamp(ratio, 0.8, 1.2)).mean()
        value_loss = torch.nn.functional.mse_loss(agent["returns"], agent["values"])
        loss = policy_loss + ent_coef * -agent["entropy"].mean() + 0.5 * value_loss
        loss.backward()
        # tolerance stays (vs SB3's formulas): the batched loss reduces (S, N) tensors, SB3 one agent's (N,)
        torch.testing.assert_close(terms.loss[s], loss, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(terms.policy_loss[s], policy_loss, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(terms.value_loss[s], value_loss, rtol=1e-12, atol=1e-12)
        for name in ("log_prob", "values", "entropy")[:3 if ent_coef else 2]:
            torch.testing.assert_close(inputs[name].grad[s], agent[name].grad, rtol=1e-12, atol=1e-15)
    # the entropy is reported either way, and enters the loss only with a coefficient
    torch.testing.assert_close(terms.entropy_loss, -inputs["entropy"].detach().mean(1))
    assert (inputs["entropy"].grad is None) == (ent_coef == 0)


def test_ppo_loss_with_a_bias_ratio_of_one_is_plain_ppo_to_the_bit():
    """TSB's surrogate with ρ^φ ≡ 1 is PPO's: the one loss serves both, the clipped ratio is ρ's."""
    inputs = _loss_inputs(agents=2, samples=40, seed=1)
    plain = ppo_loss(clip_range=0.1, vf_coef=0.5, **inputs)
    biased = ppo_loss(clip_range=0.1, vf_coef=0.5, bias_ratio=torch.ones(2, 40, dtype=torch.float64), **inputs)
    assert torch.equal(plain.loss, biased.loss) and torch.equal(plain.ratio, biased.ratio)
    tilted = ppo_loss(clip_range=0.1, vf_coef=0.5, bias_ratio=torch.full((2, 40), 1.5, dtype=torch.float64), **inputs)
    assert not torch.allclose(tilted.policy_loss, plain.policy_loss)
    assert torch.equal(tilted.value_loss, plain.value_loss)


def test_the_batched_package_keeps_the_modules_names():
    """``taskexp.trainers.batched`` is a package (issue 18); what the one module offered is importable from it,
    and the PPO core is the module that holds rollout, GAE and update."""
    import taskexp.trainers.batched as batched
    from taskexp.trainers.batched import ppo

    for name in ("train_group", "plan_groups", "group_key", "group_size", "check_group", "get_group_env",
                 "BatchedPPO", "BatchedPolicy", "GaussianHead", "TaskSpaceHead", "task_kinematics", "Batch",
                 "Rollout", "ppo_update", "returns_and_advantages", "make_optimizer", "tune_malloc",
                 "update_statistics", "agent_generator", "GROUP_SIZE", "PYBULLET_WORLD_MIB"):
        assert name in batched.__all__ and hasattr(batched, name), name
    assert batched.collect_rollout is ppo.collect_rollout and batched.ppo_update is ppo.ppo_update
    assert ppo.ppo_loss is ppo_loss


# ---- one update against SB3's PPO.train() -----------------------------------------------------------


def sb3_ppo(config: RunConfig, steps: int) -> PPO:
    """SB3's PPO (the method's algorithm, on the method's environment: RRL's residual wrapper) exactly as
    taskexp.trainers.sb3 builds it, with a rollout of ``steps`` steps per copy."""
    hp, method = config.hyperparameters, get_method(config.method)
    env = method.wrap_env(make_vec_env(config.env, hp.episodes_per_update, seed=config.seed), config)
    policy_class, policy_kwargs = method.policy(config, env.get_attr("robot")[0])
    model = method.algorithm()(policy_class, env, learning_rate=hp.learning_rate, n_steps=steps,
                               batch_size=hp.batch_size, n_epochs=hp.n_epochs, gamma=config.gamma,
                               gae_lambda=hp.gae_lambda, clip_range=hp.clip_range, ent_coef=hp.ent_coef,
                               max_grad_norm=hp.max_grad_norm, policy_kwargs=policy_kwargs, device="cpu", seed=0)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


#: The PPO hyperparameters of the update tests: the task's (network widths, entropy coefficient)
#: with three epochs of four minibatches of 40 samples from a rollout of 16 steps (planar: 10 copies)
#: or 40 steps (TIAGo: 4 copies); the shelf's entropy coefficient 0.004 is part of the comparison.
UPDATE_CASES = [(env, method) for env in ("planar-reach", "tiago-reach", "tiago-shelf") for method in ("ppo", "taas")] \
    + [("planar-reach", "rrl"), ("tiago-shelf-v1", "rrl")]  # RRL: SB3 on the residual wrapper (ResidualPolicy)


@pytest.mark.parametrize(("env", "method"), UPDATE_CASES)
def test_one_update_with_one_agent_is_sb3s_ppo_train(env, method, monkeypatch):
    planar = env == "planar-reach"
    hp = replace(get_env_spec(env).hyperparameters, n_epochs=3, batch_size=40, **({} if planar else
                                                                                  {"episodes_per_update": 4}))
    config = run_config(method, seed=5, env=env, hyperparameters=hp, **({"nsr": 60.0} if method == "taas" else {}))
    steps = 16 if planar else 40
    model = sb3_ppo(replace(config, trainer="sb3"), steps=steps)
    samples = steps * hp.episodes_per_update
    data = fill_rollout_buffer(model, env, np.random.default_rng(6))
    group = BatchedPPO([config])
    assert set(group.policy.sb3_state_dict(0)) == set(model.policy.state_dict())
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    before = {name: tensor.clone() for name, tensor in model.policy.state_dict().items()}
    rng = np.random.default_rng(8)
    permutations = [rng.permutation(samples) for _ in range(hp.n_epochs)]
    pending = iter(permutations)
    monkeypatch.setattr(np.random, "permutation", lambda size: next(pending))
    model.train()

    obs = torch.from_numpy(data["observations"])[None]
    batch = Batch(obs, torch.from_numpy(data["actions"])[None], torch.from_numpy(data["log_probs"])[None],
                  torch.from_numpy(data["advantages"])[None], torch.from_numpy(data["returns"])[None],
                  group.policy.head.features(obs))
    orders = iter(torch.from_numpy(p)[None] for p in permutations)
    ppo_update(group.policy, group.optimizer, batch, hp, lambda: next(orders))
    ours, theirs = group.policy.sb3_state_dict(0), model.policy.state_dict()
    for name, tensor in theirs.items():  # tolerance stays (vs SB3): nn.Linear vs baddbmm, through 12 Adam steps
        assert torch.allclose(ours[name], tensor, atol=1e-5, rtol=0), (name, (ours[name] - tensor).abs().max())
    moved = max((tensor - before[name]).abs().max().item() for name, tensor in theirs.items())
    assert moved > 1e-4  # the update did change the parameters (guard against a vacuous comparison)
    if hp.ent_coef:  # the shelf: the comparison does see the entropy term (per agent and minibatch, as SB3's)
        group.policy.load_sb3_state_dict(0, before)
        orders = iter(torch.from_numpy(p)[None] for p in permutations)
        ppo_update(group.policy, make_optimizer(group.policy.parameters(), hp.learning_rate), batch,
                   replace(hp, ent_coef=0.0), lambda: next(orders))
        without = group.policy.sb3_state_dict(0)
        assert max((without[name] - tensor).abs().max().item() for name, tensor in theirs.items()) > 1e-4
    group.close()
    model.env.close()


@pytest.mark.parametrize("env", ["planar-reach", "tiago-shelf-v1"])
def test_one_tsb_update_with_one_agent_is_tsbppos_train(env, monkeypatch):
    """TSB: the same rollout data plus each episode's bias sample, context and old log-density (a little off, so
    that the separately clipped bias ratio clips), the same minibatch order: the batched update gives
    :meth:`TSBPPO.train`'s parameters, the bias policy's (``W``, ``w₀``, ``log σ``) included."""
    planar = env == "planar-reach"
    hp = replace(get_method("tsb").hyperparameters(get_env_spec(env).hyperparameters), n_epochs=3, batch_size=40,
                 **({} if planar else {"episodes_per_update": 4}))
    config = run_config("tsb", seed=5, env=env, hyperparameters=hp)
    steps = 16 if planar else 40
    model = sb3_ppo(replace(config, trainer="sb3"), steps=steps)
    data = fill_rollout_buffer(model, env, np.random.default_rng(6))
    rng = np.random.default_rng(9)
    E = hp.episodes_per_update
    with torch.no_grad():
        prior = model.policy.x_prior.numpy()
        contexts = torch.from_numpy((prior + rng.normal(0, 0.1, (E, len(prior)))).astype(np.float32))
        distribution = model.policy.bias_distribution(contexts)
        targets = distribution.mean + model.policy.bias_log_std.exp() * torch.from_numpy(
            rng.normal(size=(E, len(prior))).astype(np.float32))
        old_log_prob = distribution.log_prob(targets) + torch.from_numpy(rng.normal(0, 0.15, E).astype(np.float32))
    model.rollout_buffer.set_episodes(targets, contexts, old_log_prob)
    group = BatchedPPO([config])
    assert set(group.policy.sb3_state_dict(0)) == set(model.policy.state_dict())
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    before = {name: tensor.clone() for name, tensor in model.policy.state_dict().items()}
    samples = steps * E
    permutations = [rng.permutation(samples) for _ in range(hp.n_epochs)]
    pending = iter(permutations)
    monkeypatch.setattr(np.random, "permutation", lambda size: next(pending))
    model.train()

    obs = torch.from_numpy(data["observations"])[None]
    bias = BiasEpisodes(targets[None], contexts[None], old_log_prob[None])
    episodes = torch.arange(samples)[None] // steps  # SB3's order: sample e·T + t is of episode (copy) e
    batch = Batch(obs, torch.from_numpy(data["actions"])[None], torch.from_numpy(data["log_probs"])[None],
                  torch.from_numpy(data["advantages"])[None], torch.from_numpy(data["returns"])[None],
                  group.policy.head.features(obs), episodes, bias)
    orders = iter(torch.from_numpy(p)[None] for p in permutations)
    ppo_update(group.policy, group.optimizer, batch, hp, lambda: next(orders))
    ours, theirs = group.policy.sb3_state_dict(0), model.policy.state_dict()
    for name, tensor in theirs.items():  # tolerance stays (vs SB3): nn.Linear vs baddbmm, through 12 Adam steps
        assert torch.allclose(ours[name], tensor, atol=1e-5, rtol=0), (name, (ours[name] - tensor).abs().max())
    for name in ("bias_net.weight", "bias_net.bias", "bias_log_std"):  # the bias policy did learn
        assert (theirs[name] - before[name]).abs().max() > 1e-4, name
    # the bias ratio matters: without it (ρ^φ ≡ 1) the local policy ends elsewhere
    group.policy.load_sb3_state_dict(0, before)
    orders = iter(torch.from_numpy(p)[None] for p in permutations)
    ppo_update(group.policy, make_optimizer(group.policy.parameters(), hp.learning_rate),
               replace(batch, episodes=None, bias=None), hp, lambda: next(orders))
    assert (group.policy.sb3_state_dict(0)["action_net.weight"] - theirs["action_net.weight"]).abs().max() > 1e-5
    group.close()
    model.env.close()


# ---- independence of the agents of a group ---------------------------------------------------------


INDEPENDENCE_CASES = [("planar-reach", "ppo"), ("planar-reach", "taas"), ("planar-reach", "rrl"),
                      ("planar-reach", "tsb"), ("tiago-reach", "ppo"),
                      pytest.param("tiago-reach", "taas", marks=pytest.mark.slow),
                      pytest.param("tiago-shelf", "taas", marks=pytest.mark.slow)]


@pytest.mark.parametrize(("env", "method"), INDEPENDENCE_CASES)
def test_an_agent_learns_the_same_alone_as_in_a_group(env, method):
    planar = env == "planar-reach"
    updates, hp = (2, SMALL) if planar else (1, tiago_hyperparameters(env))

    def config(seed: int, std: float, nsr: float) -> RunConfig:
        options: dict[str, Any] = {"nsr": nsr} if method == "taas" else {}
        return run_config(method, seed=seed, std=std, env=env, hyperparameters=hp, **options)

    together = BatchedPPO([config(0, 0.5, 0.0), config(1, 0.7, 50.0), config(2, 1.0, 90.0)])
    alone = BatchedPPO([config(1, 0.7, 50.0)])
    for group in (together, alone):
        for _ in range(updates):
            group.train(group.collect_rollout())
        group.close()
    grouped, single = together.policy.sb3_state_dict(1), alone.policy.sb3_state_dict(0)
    for name in single:  # bit for bit: the batched trainer is batch invariant (tests/test_batch_invariance.py)
        assert torch.equal(grouped[name], single[name]), (name, (grouped[name] - single[name]).abs().max())
    assert not torch.allclose(together.policy.sb3_state_dict(0)["action_net.weight"], single["action_net.weight"])


@pytest.mark.parametrize("env", ["tiago-reach", "tiago-shelf"])
def test_each_agents_copies_are_those_of_make_vec_env_for_its_seed(env):
    """Training copies (seed s) and evaluation copies (episode seed s + EVAL_SEED_OFFSET) of agent s, as the
    SB3 trainer builds them: the same goals, starts and trajectories, through the next episode's reset."""
    seeds, copies = (3, 11), 2
    for episode_seeds in (None, [seed + EVAL_SEED_OFFSET for seed in seeds]):
        group = get_group_env(env)(seeds, copies, episode_seeds)
        alone = [make_vec_env(env, copies, seed, None if episode_seeds is None else episode_seeds[s])
                 for s, seed in enumerate(seeds)]
        actions = np.random.default_rng(4).uniform(-1, 1, (3, len(seeds) * copies, 7))
        for _ in range(2):  # this episode, then the next (the shelf draws a new goal and start)
            observations = [group.reset(), np.concatenate([vec.reset() for vec in alone])]
            assert np.array_equal(*observations)
            assert np.array_equal(group.get_attr("goal"), [goal for vec in alone for goal in vec.get_attr("goal")])
            for action in actions:
                obs, reward, _, _ = group.step(action)
                single = [vec.step(action[s * copies:(s + 1) * copies]) for s, vec in enumerate(alone)]
                assert np.array_equal(obs, np.concatenate([result[0] for result in single]))
                assert np.array_equal(reward, np.concatenate([result[1] for result in single]))
        goals = group.get_attr("goal")
        assert (env == "tiago-reach") == np.allclose(goals[0], goals[1])  # a trial per seed; the shelf: per copy
        for vec in (group, *alone):
            vec.close()


@pytest.mark.parametrize("method", ["rrl", "tsb"])
def test_a_deterministic_residual_evaluation_is_evaluate_policys_on_the_residual_environment(method):
    """The batched evaluation of an RRL / TSB agent holding an SB3 model's weights gives ``evaluate_policy``'s
    metrics on the SB3 trainer's evaluation copies (TSB: targets ``μ(c)`` of a bias policy with ``W ≠ 0``,
    :meth:`TSBMethod.prepare_evaluation`), the action norm of the executed ``u = a + b`` included (not of ``a``)."""
    from taskexp.agents.evaluation import evaluate_policy

    config = run_config(method, seed=4, hyperparameters=SMALL)
    model = sb3_ppo(replace(config, trainer="sb3"), steps=config.horizon)
    if method == "tsb":
        with torch.no_grad():
            model.policy.bias_net.weight.copy_(torch.tensor([[0.3, -0.2], [0.1, 0.4]]))
            model.policy.bias_net.bias.copy_(torch.tensor([0.05, -0.1]))
    group = BatchedPPO([config])
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    ours = group.evaluate(3, True, [0])[0]
    eval_env = get_method(method).wrap_env(make_vec_env(config.env, 2, seed=config.seed,
                                                        episode_seed=config.seed + EVAL_SEED_OFFSET), config)
    get_method(method).prepare_evaluation(eval_env, model, deterministic=True)
    theirs = evaluate_policy(model.policy, eval_env, 3, config.horizon, config.gamma, deterministic=True, seed=0)
    assert ours.mean_return == theirs.mean_return and ours.success == theirs.success
    # tolerance stays (vs SB3's evaluate_policy): its policy's kernels and its order of the sums are others
    assert math.isclose(ours.performance, theirs.performance, rel_tol=1e-9)
    assert math.isclose(ours.rms_action_norm, theirs.rms_action_norm, rel_tol=1e-6)
    residual_only = np.sqrt(np.mean(np.sum(model.policy.predict(eval_env.reset(), deterministic=True)[0] ** 2, -1)))
    assert not math.isclose(ours.rms_action_norm, residual_only, rel_tol=1e-2)
    for vec in (group, eval_env, model.env):
        vec.close()


@pytest.mark.parametrize(("env", "method"), [(env, method) for env in ("tiago-reach", "tiago-shelf")
                                              for method in ("ppo", "taas")]
                         + [(env, method) for env in ("tiago-shelf-v1", "planar-reach") for method in ("rrl", "tsb")])
def test_a_tiago_rollout_is_what_sb3s_policy_and_environments_give(env, method):
    """A batched rollout of one agent holding an SB3 model's weights, checked against SB3: its stored values
    and log-probabilities are SB3's ``evaluate_actions`` of the stored observations and actions; the SB3
    trainer's copies (``make_vec_env``, same seed, wrapped by the method: RRL's ``u = a + G·b``) replaying the
    clipped actions give the stored observations and rewards; the truncated last step is bootstrapped with
    SB3's value of the terminal observation (RRL: with its base action, the critic reading the rest). TSB: each
    copy's bias sample has ``TSBPolicy``'s log-density of its goal, and replaying starts from those targets."""
    hp = tiago_hyperparameters(env)
    config = run_config(method, seed=7, env=env, hyperparameters=hp)
    model = sb3_ppo(replace(config, trainer="sb3"), steps=config.horizon)
    group = BatchedPPO([config])
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    rollout = group.collect_rollout()
    T, E = config.horizon, hp.episodes_per_update
    obs, actions = rollout.obs[:, 0], rollout.actions[:, 0]  # (T, E, ...)
    with torch.no_grad():
        values, log_probs, _ = model.policy.evaluate_actions(obs.reshape(T * E, -1), actions.reshape(T * E, -1))
    # tolerance stays (vs SB3's policy): baddbmm vs nn.Linear; TAAS: the Jacobi eSVD vs LAPACK's
    assert torch.allclose(values.view(T, E), rollout.values[:, 0], atol=1e-5, rtol=0)
    assert torch.allclose(log_probs.view(T, E), rollout.log_probs[:, 0], atol=1e-4, rtol=1e-5)
    residual = method in ("rrl", "tsb")
    if not residual:  # (the residuals' box is the joint limits widened by G: its residuals stay inside)
        assert float(actions.abs().max()) > float(group.high.max())  # some actions were clipped before sending
    replay = get_method(method).wrap_env(make_vec_env(env, E, seed=config.seed), config)
    first = replay.reset()
    if method == "tsb":  # x ~ φ(·|c) per copy, its log-density TSBPolicy's, c the copy's goal
        bias = group.bias
        assert bias is not None and not torch.allclose(bias.targets[0, 0], bias.targets[0, 1])
        assert np.allclose(bias.contexts[0].numpy(), replay.contexts, atol=1e-6)
        with torch.no_grad():
            density = model.policy.bias_distribution(bias.contexts[0]).log_prob(bias.targets[0])
        assert torch.allclose(bias.old_log_prob[0], density, atol=1e-5, rtol=0)
        first = replay.retarget(bias.targets[0].double().numpy())
    assert np.array_equal(first, obs[0].numpy())
    low, high = replay.action_space.low, replay.action_space.high
    for t in range(T):
        next_obs, reward, dones, infos = replay.step(np.clip(actions[t].numpy(), low, high))
        if residual:  # the base action was added (u = clip(a + b))
            assert np.abs(replay.executed_actions - np.clip(actions[t].numpy(), low, high)).max() > 1e-3, t
        assert np.array_equal(reward, rollout.env_rewards[t, 0]), t
        if t + 1 < T:
            assert not dones.any() and np.array_equal(next_obs, obs[t + 1].numpy()), t
    assert dones.all() and all(info.get("TimeLimit.truncated", False) for info in infos)
    terminal = torch.from_numpy(np.stack([info["terminal_observation"] for info in infos]))
    with torch.no_grad():
        bootstrapped = model.policy.predict_values(terminal).flatten()
    expected = torch.from_numpy(rollout.env_rewards[-1, 0]) + config.gamma * bootstrapped
    assert torch.allclose(rollout.rewards[-1, 0], expected, atol=1e-5, rtol=0)  # tolerance stays: SB3's value net
    assert torch.equal(rollout.rewards[:-1, 0], torch.from_numpy(rollout.env_rewards[:-1, 0]))
    for vec in (group, replay, model.env):
        vec.close()


@pytest.mark.parametrize(("env", "method"), [("planar-reach", "ppo"), ("planar-reach", "tsb"),
                                              pytest.param("tiago-reach", "ppo", marks=pytest.mark.slow)])
def test_an_evaluation_on_the_training_copies_leaves_training_as_it_was(env, method):
    """Reaching evaluates on the training copies (they face the run's trial); afterwards every copy is back
    where the rollout left it, so training continues exactly as without the evaluation (TSB: the evaluation's
    bias targets do not carry over; the next rollout draws its own)."""
    hp = SMALL if env == "planar-reach" else tiago_hyperparameters(env)
    evaluated, plain = (BatchedPPO([run_config(method, seed=seed, env=env, hyperparameters=hp) for seed in (2, 5)])
                        for _ in range(2))
    for group in (evaluated, plain):
        group.collect_rollout()
    assert evaluated.evaluation_env(2)[0] is evaluated.env
    evaluated.evaluate(3, False, [0, 1])  # 2 copies per agent, 2 rounds
    rollouts = [group.collect_rollout() for group in (evaluated, plain)]
    for field in ("obs", "actions", "rewards"):
        assert torch.equal(getattr(rollouts[0], field), getattr(rollouts[1], field)), field
    for group in (evaluated, plain):
        group.close()


def test_shelf_evaluations_have_episodes_of_their_own_and_start_afresh_after_training():
    group = BatchedPPO([run_config("ppo", seed=seed, env="tiago-shelf", hyperparameters=tiago_hyperparameters(
        "tiago-shelf")) for seed in (2, 5)])
    env, copies = group.evaluation_env(2)
    assert env is not group.env and copies == 2 and group.evaluation_env(2)[0] is env  # kept between curve points
    reference = [make_vec_env("tiago-shelf", 2, seed, episode_seed=seed + EVAL_SEED_OFFSET) for seed in (2, 5)]
    assert np.array_equal(env.get_attr("goal"), [goal for vec in reference for goal in vec.get_attr("goal")])
    group.evaluate(2, True, [0, 1])
    group.restart_evaluations()  # before the final evaluation: fresh copies, as the SB3 trainer's
    assert group.evaluation_env(2)[0] is not env
    assert np.array_equal(group.evaluation_env(2)[0].get_attr("goal"),
                          [goal for vec in reference for goal in vec.get_attr("goal")])
    for vec in (group, *reference):
        vec.close()


def test_results_do_not_depend_on_the_group():
    def rows(configs):
        return [[(kind, data) for kind, data in result if kind != "summary"] for result in train_group(configs)]

    configs = [run_config("ppo", seed=seed, std=std, steps=1_200, curve_every=2, eval_episodes=3, curve_episodes=2,
                          hyperparameters=SMALL) for seed, std in ((3, 0.3), (4, 1.0))]
    grouped, alone = rows(configs)[1], rows(configs[1:])[0]
    assert dict(grouped)["curve"]["step"] == [0, 1_200]
    # Equal exactly: the batched trainer is batch invariant (docs/batched.md § Batch invariance).
    assert grouped == alone


# ---- end to end ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_short_batched_taas_run_learns_on_an_easy_trial():
    config = run_config("taas", seed=EASY_SEED, std=0.5, steps=30_000, curve_every=5)
    rows = train(config)  # a single batched run: a group of one
    curve = next(data for kind, data in rows if kind == "curve")
    stochastic = next(data for kind, data in rows if kind == "eval" and data["mode"] == "stochastic")
    training = next(data for kind, data in rows if kind == "train_curve")
    assert curve["step"] == [0, 15_000, 30_000]
    assert training["step"] == list(range(0, 30_000, 3_000)) and training["episodes"] == 10
    assert stochastic["mean_return"] > curve["mean_return"][0] + 50, (curve, stochastic)
    assert training["mean_return"][-1] > training["mean_return"][0] + 50, training
    assert next(data for kind, data in rows if kind == "eval" and data["mode"] == "deterministic")["success"]


ROWS_CASES = [("planar-reach", "ppo"), ("planar-reach", "rrl"), ("planar-reach", "tsb"),
              pytest.param("tiago-reach", "taas", marks=pytest.mark.slow),
              pytest.param("tiago-shelf", "ppo", marks=pytest.mark.slow)]


@pytest.mark.parametrize(("env", "method"), ROWS_CASES)
def test_rows_have_the_keys_of_the_sb3_trainer(env, method):
    if env == "planar-reach":
        settings, steps = {"curve_every": 1}, 3_000
    else:  # one update of 2 episodes; curve points before and after it; evaluations of 2 episodes
        settings, steps = dict(curve_every=1, curve_episodes=2, eval_episodes=3, steps=1_000,
                               hyperparameters=tiago_hyperparameters(env)), 1_000
    batched = train(run_config(method, env=env, **settings))
    reference = train(run_config(method, env=env, trainer="sb3", **settings))
    assert [kind for kind, _ in batched] == [kind for kind, _ in reference]
    for (kind, ours), (_, theirs) in zip(batched, reference, strict=True):
        extra = {"group_size", "batch_invariant"} if kind == "summary" else set()
        assert set(ours) == set(theirs) | extra, kind
        if kind in ("curve", "train_curve"):
            assert ours["step"] == theirs["step"] and ours["episodes"] == theirs["episodes"]
        if kind == "eval":
            assert ours["mode"] == theirs["mode"] and ours["episodes"] == theirs["episodes"]
        if kind == "bias":  # TSB: one entry per update, the same prior, episodes and shapes
            for key in ("step", "episodes", "x_prior", "initial_sigma"):
                assert ours[key] == theirs[key], key
            for key in ("mean", "goal", "sample", "final_weight", "final_offset"):
                assert np.shape(ours[key]) == np.shape(theirs[key]), key
    summary = dict(batched)["summary"]
    assert summary["trainer"] == "batched" and summary["group_size"] == 1 and summary["steps"] == steps


# ---- groups ----------------------------------------------------------------------------------------


def jobs(method: str, seeds: range, **kwargs) -> list[tuple[int, dict]]:
    return [(seed, run_config(method, seed=seed, **kwargs).to_config()) for seed in seeds]


def test_group_key_ignores_seed_std_and_nsr_but_not_the_null_space_parameter():
    base = run_config("taas", seed=0).to_config()
    assert group_key(base) == group_key(run_config("taas", seed=9, std=0.2, nsr=99.9).to_config())
    assert group_key(base) != group_key(run_config("taas", nsr=100.0).to_config())
    assert group_key(base) != group_key(run_config("ppo").to_config())
    assert group_key(base) != group_key(run_config("taas", steps=6_000).to_config())
    assert group_key(run_config("taas", trainer="sb3").to_config()) is None


def test_plan_groups_covers_every_job_once_in_compatible_groups_sized_to_the_machine():
    todo = (jobs("taas", range(0, 30), std=1.0) + jobs("taas", range(30, 60), std=0.3, nsr=0.0)
            + jobs("taas", range(60, 70), nsr=100.0) + jobs("ppo", range(70, 73)) + jobs("ppo", range(73, 74),
                                                                                        trainer="sb3"))
    groups = plan_groups(todo, workers=2)
    assert sorted(job for group in groups for job, _ in group) == list(range(74))
    assert all(len({group_key(config) for _, config in group}) == 1 for group in groups)
    assert all(len(group) <= GROUP_SIZE for group in groups)
    assert [len(group) for group in groups] == sorted((len(group) for group in groups), reverse=True)
    # 60 compatible TAAS jobs need 3 groups of ≤ 25; with the NSR-100 and PPO groups that makes 5, one
    # short of a multiple of the 2 workers, so the largest kind is split once more: 4 even groups of 15.
    sizes = sorted(len(group) for group in groups if group_key(group[0][1]) == group_key(todo[0][1]))
    assert sizes == [15, 15, 15, 15]
    assert [job for group in groups for job, _ in group if job >= 73] == [73]  # the SB3 job alone
    assert sum(group_key(group[0][1]) is not None for group in groups) == 6


def test_plan_groups_splits_a_small_sweep_over_the_workers():
    groups = plan_groups(jobs("ppo", range(10)), workers=2)
    assert [len(group) for group in groups] == [5, 5]
    assert [job for group in groups for job, _ in group] == list(range(10))
    assert [len(group) for group in plan_groups(jobs("ppo", range(1)), workers=4)] == [1]
    assert [len(group) for group in plan_groups(jobs("ppo", range(60)), workers=1)] == [20, 20, 20]
    with pytest.raises(TaskexpError):
        plan_groups([], workers=0)


def test_a_group_must_share_everything_but_seed_std_and_nsr():
    with pytest.raises(TaskexpError, match="agree"):
        BatchedPPO([run_config("taas", nsr=50.0), run_config("taas", nsr=100.0)])
    with pytest.raises(TaskexpError, match="agree"):
        BatchedPPO([run_config("ppo"), run_config("ppo", steps=6_000)])
    with pytest.raises(TaskexpError, match="trainer 'batched'"):
        BatchedPPO([run_config("ppo", trainer="sb3")])


def test_plan_groups_caps_tiago_groups_by_their_memory():
    assert group_size("planar-reach") == GROUP_SIZE and group_size("tiago-reach") == 10
    # A TIAGo copy is a PyBullet world (~29 MiB): caps keep a group's worlds within ~3.5 GiB.
    for env in ENVIRONMENTS.values():
        if env.task != "planar-reach" and env.group_size is not None:
            copies = env.hyperparameters.episodes_per_update + (10 if env.new_goal_each_episode else 0)
            assert env.group_size * copies * 29 <= 3_500, env.name
    reach = [(seed, run_config("taas", seed=seed, env="tiago-reach").to_config()) for seed in range(30)]
    shelf = [(100 + seed, run_config("ppo", seed=seed, env="tiago-shelf").to_config()) for seed in range(9)]
    groups = plan_groups(reach + shelf, workers=2)
    sizes = {env: sorted(len(group) for group in groups if group[0][1]["env"] == env) for env in ("tiago-reach",
                                                                                                 "tiago-shelf")}
    assert sizes == {"tiago-reach": [10, 10, 10], "tiago-shelf": [3, 3, 3]}  # 6 groups: a multiple of 2 workers
    assert [len(group) for group in plan_groups(reach, workers=2, max_size=30)] == [15, 15]


def test_the_batched_trainer_is_the_default_exactly_where_it_runs():
    fixed_robot = {name for name, spec in ENVIRONMENTS.items() if not spec.robots and get_group_env(name) is not None}
    assert fixed_robot | {"reach"} == set(BATCHED_ENVS) == {"planar-reach", "tiago-reach", "tiago-shelf",
                                                            "tiago-reach-v1", "tiago-shelf-v1", "reach"}
    assert get_group_env("reach[panda]") is not None  # an arm's group env is built from its env id
    with pytest.raises(TaskexpError, match="env id"):
        get_group_env("reach")
    for env in BATCHED_ENVS:
        robot = {"robot": "panda"} if env == "reach" else {}
        for method in ("ppo", "taas"):
            assert RunConfig(env, method, std=1.0, seed=0, steps=3_000, **robot).trainer == "batched"
    # RRL and TSB run batched when asked; their stored runs are SB3's, which stays their default
    assert RunConfig("tiago-reach", "rrl", std=1.0, seed=0, steps=3_000).trainer == "sb3"
    assert RunConfig("tiago-shelf", "tsb", std=1.0, seed=0, steps=3_000).trainer == "sb3"
    assert RunConfig("tiago-shelf", "tsb", std=1.0, seed=0, steps=3_000, trainer="batched").trainer == "batched"
    assert RunConfig("tiago-reach", "gsde", std=1.0, seed=0, steps=3_000).trainer == "sb3"
    assert RunConfig("tiago-reach", "gsde", std=1.0, seed=0, steps=3_000, trainer="batched").trainer == "batched"


def test_malloc_tuning_is_applied_on_glibc():
    assert tune_malloc()
