"""``--method gsde`` on the batched trainer (:class:`~taskexp.trainers.batched.heads.StateDependentHead`).

References: SB3's own ``StateDependentNoiseDistribution`` (densities and entropies from the same features and
σ), SB3's ``PPO.collect_rollouts`` with ``use_sde`` from the same weights and the same random stream, SB3's
``PPO.train()`` from the same data and minibatch order, the closed form of the noise's law given the features,
and the batch invariance of every other head (tests/test_batch_invariance.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from rollout_data import assert_noise_follows_the_seed, assert_one_update_is_sb3s, fill_rollout_buffer, \
    rollout_differences
from stable_baselines3.common.distributions import StateDependentNoiseDistribution
from stable_baselines3.common.logger import Logger
from test_batch_invariance import assert_same_training, train_agents

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import make_vec_env
from taskexp.envs import get_env_spec
from taskexp.methods import get_method
from taskexp.trainers.batched import BatchedPPO, group_key, train_group
from taskexp.trainers.batched.heads import HeldNoise, StateDependentHead
from taskexp.trainers.sb3 import build_model

#: Small updates: 2 copies per agent, 2 epochs of 6 minibatches of the 600 samples of a planar rollout.
SMALL = replace(get_env_spec("planar-reach").hyperparameters, episodes_per_update=2, n_epochs=2, batch_size=100)


def gsde(seed: int = 0, std: float = 0.7, env: str = "planar-reach", **kwargs) -> RunConfig:
    kwargs = {"steps": 10**6, "trainer": "batched", "hyperparameters": SMALL, "curve_every": 3, "curve_episodes": 2,
              "eval_episodes": 3, **kwargs}
    return RunConfig(env, "gsde", std=std, seed=seed, **kwargs)


def sb3_model(config: RunConfig):
    """The SB3 trainer's gSDE PPO of ``config`` (``taskexp.trainers.sb3``, the method's wrapped environment)."""
    sb3 = replace(config, trainer="sb3")
    env = get_method("gsde").wrap_env(make_vec_env(sb3.env, sb3.hyperparameters.episodes_per_update, sb3.seed), sb3)
    return build_model(sb3, env)


def head_of(group: BatchedPPO) -> StateDependentHead:
    head = group.policy.head
    assert isinstance(head, StateDependentHead)
    return head


# ---- declaration, configuration, groups ------------------------------------------------------------


def test_gsde_runs_batched_when_asked_and_keeps_sb3_as_its_default():
    method = get_method("gsde")
    assert method.batched_head == "gaussian-sde" and not method.batched_default
    assert RunConfig("planar-reach", "gsde", 1.0, 0, 3000).trainer == "sb3"  # the stored runs' trainer
    group = BatchedPPO([gsde(std=0.4)])
    head = head_of(group)
    assert head.log_std.shape == (1, 64, 4) and torch.allclose(head.log_std.exp(), torch.tensor(0.4))
    model = sb3_model(gsde(std=0.4))
    assert set(group.policy.sb3_state_dict(0)) == set(model.policy.state_dict())
    assert group.policy.sb3_state_dict(0)["log_std"].shape == model.policy.log_std.shape
    group.close()
    model.env.close()


def test_std_varies_within_a_group_the_sampling_frequency_does_not():
    configs = [gsde(seed=0, std=1.0), gsde(seed=1, std=0.3)]
    assert len({group_key(config.to_config()) for config in configs}) == 1
    assert group_key(gsde(sde_sample_freq=50).to_config()) != group_key(configs[0].to_config())
    assert "sde_sample_freq" not in RunConfig("planar-reach", "ppo", 1.0, 0, 3000).to_config()


# ---- (1) the distribution is SB3's -----------------------------------------------------------------


@pytest.mark.parametrize("std", [0.05, 0.7, 2.0])
def test_log_prob_and_entropy_are_sb3s_state_dependent_distribution(std):
    """For random features z ≥ 0, means and σ (per entry), our density and entropy of every agent equal
    ``StateDependentNoiseDistribution(full_std=True)``'s with the same z, μ and log σ."""
    group = BatchedPPO([gsde(seed=0, std=std), gsde(seed=1, std=std)])
    head = head_of(group)
    generator = torch.Generator().manual_seed(4)
    with torch.no_grad():
        head.log_std.add_(0.3 * torch.randn(head.log_std.shape, generator=generator))
    latent = torch.relu(torch.randn(2, 50, 64, generator=generator))
    mean, actions = torch.randn(2, 50, 4, generator=generator), torch.randn(2, 50, 4, generator=generator)
    ours = head.distribution(latent, mean, update=True)
    for agent in range(2):
        theirs = StateDependentNoiseDistribution(4, full_std=True)
        theirs.proba_distribution_net(64)
        theirs.proba_distribution(mean[agent], head.log_std[agent], latent[agent])
        assert torch.allclose(head.log_prob(ours, actions)[agent], theirs.log_prob(actions[agent]), rtol=1e-5,
                              atol=1e-5)
        assert torch.allclose(head.entropy(ours)[agent], theirs.entropy(), rtol=1e-5, atol=1e-5)
    group.close()


def test_the_noise_given_the_features_has_the_variance_of_the_density():
    """With z fixed and ε ~ N(0, I) per entry, ``u − μ = zᵀ(σ ⊙ ε)`` is ``N(0, Σ_i z_i² σ_ij²)`` per joint: 20,000
    matrices (one copy each) give that variance (5 standard errors) and uncorrelated joints."""
    group = BatchedPPO([gsde(seed=0, std=0.5)])
    head = head_of(group)
    with torch.no_grad():
        head.log_std.add_(0.4 * torch.randn(head.log_std.shape, generator=torch.Generator().manual_seed(2)))
    copies = 20_000
    latent = torch.relu(torch.randn(1, 64, generator=torch.Generator().manual_seed(3))).expand(1, copies, 64)
    mean = torch.zeros(1, copies, 4)
    noise = head.episode_noise([torch.Generator().manual_seed(9)], copies, 10)
    distribution = head.distribution(latent, mean)
    deviations = head.sample(distribution, noise[0])[0].double()
    variance = distribution.scale[0, 0].double() ** 2 - head.EPSILON
    assert torch.all((deviations.var(0) / variance - 1).abs() < 5 * (2 / copies) ** 0.5)
    deviations = deviations.detach()
    assert float((torch.corrcoef(deviations.T) - torch.eye(4)).abs().max()) < 5 / copies**0.5
    group.close()


# ---- (2) equivalence with SB3's PPO ----------------------------------------------------------------


def test_two_rollouts_are_sb3s_gsde_rollouts_from_the_same_weights_and_stream():
    """An agent holding an SB3 gSDE PPO's weights, its noise stream in the state of torch's global stream: over two
    consecutive rollouts (one episode per copy) it stores SB3's actions, log-probabilities, values, observations and
    rewards, and its exploration matrices are the ones SB3 drew (``reset_noise`` at each rollout's start).

    Measured: the first steps agree to 1e-7 (SB3 forms ``zᵀM`` by ``bmm``, we by an element-wise product and
    sum, for batch invariance); the planar arm's motion amplifies that rounding to ≈ 1e-4 by the 300th step."""
    config = gsde(seed=3, std=0.8)
    T, E = config.horizon, SMALL.episodes_per_update
    model = sb3_model(config)
    group = BatchedPPO([config])
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    head = head_of(group)
    state = 20261222
    group.noise_streams[0] = torch.Generator().manual_seed(state)
    replica = torch.Generator().manual_seed(state)
    torch.manual_seed(state)
    _, callback = model._setup_learn(2 * E * T, None)
    for rollout in range(2):
        expected = head.episode_noise([replica], E, T)
        ours = group.collect_rollout()
        assert model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=T)
        sigma = head.log_std[0].detach().exp()
        assert torch.allclose(model.policy.action_dist.exploration_matrices, expected[0][0] * sigma), rollout
        for name, (difference, atol) in rollout_differences(model.rollout_buffer, ours).items():
            assert float(difference[:100].max()) < atol, (rollout, name)  # rounding: noise by sum, SB3's by bmm
            assert float(difference.max()) < 5e-4, (rollout, name)  # ... which the arm's motion amplifies
    group.close()
    model.env.close()


@pytest.mark.parametrize("env", ["planar-reach", "tiago-reach-v1"])
def test_one_update_with_one_agent_is_sb3s_gsde_train(env, monkeypatch):
    """The same weights, rollout data and minibatch order: one batched update gives SB3's ``PPO.train()``
    parameters with ``use_sde`` (three epochs of four minibatches, S = 1), the matrix of σ included; on the
    planar arm and on TIAGo (7 joints, the task's own hyperparameters otherwise)."""
    hp = replace(get_env_spec(env).hyperparameters, episodes_per_update=10, n_epochs=3, batch_size=40)
    config = gsde(seed=5, env=env, hyperparameters=hp)
    model = sb3_model(config)
    model.n_steps = model.rollout_buffer.buffer_size = 16
    model.rollout_buffer.reset()
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.policy.reset_noise(hp.episodes_per_update)
    data = fill_rollout_buffer(model, env, np.random.default_rng(6))
    group = BatchedPPO([config])
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    before = assert_one_update_is_sb3s(model, group, data, monkeypatch)
    assert (model.policy.state_dict()["log_std"] - before["log_std"]).abs().max() > 1e-4  # σ learns
    group.close()
    model.env.close()


# ---- (3) batch invariance --------------------------------------------------------------------------


def test_a_gsde_seed_trains_bit_for_bit_alone_and_in_a_group():
    """10 updates: rewards, ``train/*`` scalars, parameters after every update and Adam's moments of seed 0 alone
    equal its bits first and last in a group beside agents of other Stds."""
    target = gsde(seed=0, std=1.0)
    (alone,) = train_agents([target], [0], 10)
    neighbours = [gsde(seed=1, std=0.5), gsde(seed=2, std=0.2)]
    first, neighbour, last = train_agents([target, *neighbours, target], [0, 1, 3], 10)
    assert_same_training(alone, first)
    assert_same_training(alone, last)
    assert not torch.equal(alone["parameters"][-1]["log_std"], alone["initial"]["log_std"])
    assert not torch.equal(neighbour["parameters"][-1]["action_net.weight"],
                           alone["parameters"][-1]["action_net.weight"])


def test_a_gsde_runs_rows_are_the_same_alone_and_in_a_group():
    def rows(configs: list[RunConfig], place: int) -> list:
        return [(kind, data) for kind, data in train_group(configs)[place] if kind != "summary"]

    target = gsde(seed=0, std=1.0, steps=2 * 600, curve_every=1)
    alone = rows([target], 0)
    assert dict(alone)["curve"]["step"] == [0, 600, 1_200]
    assert rows([gsde(seed=4, std=0.3, steps=1_200, curve_every=1), target], 1) == alone


# ---- (4) when the matrices are drawn ---------------------------------------------------------------


@pytest.mark.parametrize("every", [-1, 1, 7, 100])
def test_matrices_are_held_for_sde_sample_freq_steps(every):
    """``HeldNoise`` gives step t block t // N's matrices (the whole episode for -1); consecutive blocks differ,
    and the executed deviations ``u − μ`` are ``zᵀ(σ ⊙ ε)`` with the block's ε."""
    group = BatchedPPO([gsde(seed=1, std=0.6, sde_sample_freq=every)])
    head = head_of(group)
    T, E = group.horizon, group.copies
    replica = torch.Generator().manual_seed(int(group.noise_streams[0].initial_seed()))
    rollout = group.collect_rollout()
    noise = head.episode_noise([replica], E, T)
    assert isinstance(noise, HeldNoise) and len(noise) == T
    held = T if every == -1 else every
    assert noise.matrices.shape[0] == -(-T // held)
    for t in (0, held - 1, min(held, T - 1), T - 1):
        assert torch.equal(noise[t], noise.matrices[t // held])
    if held < T:
        assert not torch.equal(noise[0], noise[held])
    with torch.no_grad():
        obs = rollout.obs[:, 0]  # (T, E, obs)
        latent = group.policy.policy_net.hidden(obs.reshape(1, T * E, -1)).view(T, E, -1)
        mean = group.policy.policy_net.output(latent.view(1, T * E, -1)).view(T, E, -1)
        sigma = head.log_std[0].exp()
        expected = torch.stack([mean[t] + (latent[t].unsqueeze(-1) * (sigma * noise[t][0])).sum(-2)
                                for t in range(T)])
    assert torch.allclose(rollout.actions[:, 0], expected, atol=1e-5)
    group.close()


def test_the_noise_is_reproducible_from_the_agents_seed():
    assert_noise_follows_the_seed(lambda seed: gsde(seed=seed))
