"""``--method colored`` on the batched trainer (docs/baselines.md § colored, docs/batched.md).

References: the SB3 implementation (:mod:`taskexp.methods.colored_sb3`: ``ColoredNoiseVecEnv``, ``ColoredPPO``)
from the same weights and the same noise stream, SB3's ``PPO.train()`` from the same data and minibatch order,
the closed-form correlation of the sequences (:func:`~taskexp.exploration.colored.sequence_correlation`), and
the batch invariance of every other head (tests/test_batch_invariance.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import Logger
from rollout_data import assert_noise_follows_the_seed, assert_one_update_is_sb3s, fill_rollout_buffer, \
    rollout_differences
from test_batch_invariance import assert_same_training, train_agents

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import make_vec_env
from taskexp.envs import get_env_spec
from taskexp.errors import TaskexpError
from taskexp.exploration.colored import colored_sequences, sequence_correlation, torch_seeded_generator
from taskexp.methods import get_method
from taskexp.methods.colored_sb3 import ColoredNoiseVecEnv
from taskexp.trainers.batched import BatchedPPO, group_key, plan_groups, train_group
from taskexp.trainers.batched.heads import ColoredGaussianHead
from taskexp.trainers.sb3 import build_model

#: Small updates: 2 copies per agent, 2 epochs of 6 minibatches of the 600 samples of a planar rollout.
SMALL = replace(get_env_spec("planar-reach").hyperparameters, episodes_per_update=2, n_epochs=2, batch_size=100)


def colored(seed: int = 0, std: float = 0.7, beta: float = 1.0, **kwargs) -> RunConfig:
    kwargs = {"steps": 10**6, "trainer": "batched", "hyperparameters": SMALL, "curve_every": 3, "curve_episodes": 2,
              "eval_episodes": 3, **kwargs}
    return RunConfig("planar-reach", "colored", std=std, seed=seed, beta=beta, **kwargs)


def sb3_model(config: RunConfig):
    """The SB3 trainer's ColoredPPO of ``config`` on its ColoredNoiseVecEnv (``taskexp.trainers.sb3``)."""
    sb3 = replace(config, trainer="sb3")
    env = get_method("colored").wrap_env(make_vec_env(sb3.env, sb3.hyperparameters.episodes_per_update, sb3.seed), sb3)
    assert isinstance(env, ColoredNoiseVecEnv)
    return build_model(sb3, env)


# ---- declaration, configuration, groups ------------------------------------------------------------


def test_colored_runs_batched_when_asked_and_keeps_sb3_as_its_default():
    method = get_method("colored")
    assert method.batched_head == "gaussian-colored" and not method.batched_default
    assert RunConfig("planar-reach", "colored", 1.0, 0, 3000).trainer == "sb3"
    config = colored(beta=2.0)
    assert config.trainer == "batched" and config.to_config()["beta"] == 2.0
    group = BatchedPPO([config])
    assert isinstance(group.policy.head, ColoredGaussianHead) and group.policy.head.betas == [2.0]
    assert not isinstance(group.env, ColoredNoiseVecEnv)  # the noise lives in the head, not in the environment
    model = sb3_model(config)
    assert set(group.policy.sb3_state_dict(0)) == set(model.policy.state_dict())
    group.close()
    model.env.close()


def test_agents_of_different_beta_and_std_share_a_group():
    cells = [(1.0, 0.0), (0.5, 1.0), (0.3, 2.0)]
    configs = [colored(seed=s, std=std, beta=beta) for s, (std, beta) in enumerate(cells)]
    assert len({group_key(config.to_config()) for config in configs}) == 1
    assert group_key(configs[0].to_config()) != group_key(colored(steps=6_000).to_config())
    groups = plan_groups([(i, config.to_config()) for i, config in enumerate(configs)], workers=1)
    assert [[job for job, _ in group] for group in groups] == [[0, 1, 2]]
    group = BatchedPPO(configs)
    head = group.policy.head
    assert isinstance(head, ColoredGaussianHead) and head.betas == [0.0, 1.0, 2.0]
    assert torch.allclose(head.log_std.exp()[:, 0, 0], torch.tensor([1.0, 0.5, 0.3]))
    group.close()


# ---- (1) equivalence with the SB3 implementation ---------------------------------------------------


def test_two_rollouts_are_sb3s_colored_rollouts_from_the_same_weights_and_noise_stream():
    """An agent holding a ColoredPPO's weights, its noise stream in the state of torch's global stream: over two
    consecutive episodes its rollouts store SB3's (``ColoredPPO.collect_rollouts`` on ``ColoredNoiseVecEnv``)
    actions, log-probabilities, values, observations and (time-limit bootstrapped) rewards; the noise of each
    episode is bit for bit the sequences ``ColoredNoiseVecEnv`` drew at that episode's start."""
    config = colored(seed=3, std=0.8, beta=1.5)
    T, E = config.horizon, SMALL.episodes_per_update
    model = sb3_model(config)
    group = BatchedPPO([config])
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    head = group.policy.head
    assert isinstance(head, ColoredGaussianHead)
    state = 20261222
    group.noise_streams[0] = torch.Generator().manual_seed(state)
    replica = torch.Generator().manual_seed(state)
    torch.manual_seed(state)
    _, callback = model._setup_learn(2 * E * T, None)  # resets the environment: the first episode's sequences
    env = model.env
    assert isinstance(env, ColoredNoiseVecEnv)
    for episode in range(2):
        expected = torch.from_numpy(env.colored_noise.sequences).float().permute(2, 0, 1)  # (T, E, n)
        noise = head.episode_noise([replica], E, T)[:, 0]
        assert torch.equal(noise, expected), episode
        ours = group.collect_rollout()
        assert model.collect_rollouts(env, callback, model.rollout_buffer, n_rollout_steps=T)
        for name, (difference, atol) in rollout_differences(model.rollout_buffer, ours).items():
            theirs = torch.from_numpy(getattr(model.rollout_buffer, name))
            assert torch.all(difference <= atol + 1e-5 * theirs.abs()), (episode, name)  # torch.allclose's rule
        with torch.no_grad():  # u_t = μ(s_t) + σ ε_t with this episode's sequences
            mean = group.policy.policy_net(ours.obs[:, 0:1].reshape(1, T * E, -1)).view(T, E, -1)
        assert torch.allclose(ours.actions[:, 0], mean + head.log_std[0].exp() * noise, atol=1e-6)
    group.close()
    env.close()


def test_one_update_with_one_agent_is_colored_ppos_train(monkeypatch):
    """The same weights, rollout data and minibatch order: one batched update gives ``ColoredPPO.train()``'s
    parameters (three epochs of four minibatches, S = 1)."""
    hp = replace(SMALL, episodes_per_update=10, n_epochs=3, batch_size=40)
    config = colored(seed=5, beta=2.0, hyperparameters=hp)
    model = sb3_model(config)
    model.n_steps = model.rollout_buffer.buffer_size = 16  # a short rollout of 16 steps per copy
    model.rollout_buffer.reset()
    model.set_logger(Logger(folder=None, output_formats=[]))
    data = fill_rollout_buffer(model, "planar-reach", np.random.default_rng(6))
    group = BatchedPPO([config])
    group.policy.load_sb3_state_dict(0, model.policy.state_dict())
    before = assert_one_update_is_sb3s(model, group, data, monkeypatch)
    assert max((tensor - before[name]).abs().max().item() for name, tensor in model.policy.state_dict().items()) > 1e-4
    group.close()
    model.env.close()


# ---- (2) batch invariance --------------------------------------------------------------------------


def test_a_colored_seed_trains_bit_for_bit_alone_and_in_a_group_with_other_betas():
    """10 updates: rewards, ``train/*`` scalars, parameters after every update and Adam's moments of seed 0
    (β = 1, σ = 1) alone equal its bits first and last in a group beside agents of β = 0 and β = 2."""
    target = colored(seed=0, std=1.0, beta=1.0)
    (alone,) = train_agents([target], [0], 10)
    neighbours = [colored(seed=1, std=0.5, beta=0.0), colored(seed=2, std=0.7, beta=2.0)]
    first, neighbour, last = train_agents([target, *neighbours, target], [0, 1, 3], 10)
    assert_same_training(alone, first)
    assert_same_training(alone, last)
    weights = "action_net.weight"
    assert not torch.equal(alone["parameters"][-1][weights], alone["initial"][weights])
    assert not torch.equal(neighbour["parameters"][-1][weights], alone["parameters"][-1][weights])


def test_a_colored_runs_rows_are_the_same_alone_and_in_a_group():
    def rows(configs: list[RunConfig], place: int) -> list:
        return [(kind, data) for kind, data in train_group(configs)[place] if kind != "summary"]

    target = colored(seed=0, std=1.0, beta=2.0, steps=2 * 600, curve_every=1)
    alone = rows([target], 0)
    assert dict(alone)["curve"]["step"] == [0, 600, 1_200]
    assert rows([colored(seed=4, std=0.3, beta=0.0, steps=1_200, curve_every=1), target], 1) == alone
    summary = dict(train_group([target])[0])["summary"]
    assert summary["trainer"] == "batched" and summary["batch_invariant"]


def test_the_noise_is_reproducible_from_the_agents_seed():
    assert_noise_follows_the_seed(lambda seed: colored(seed=seed))


# ---- (3) statistics of the sequences ---------------------------------------------------------------


def lag_correlation(noise: torch.Tensor, lag: int) -> float:
    """The pooled correlation of ``ε_t`` and ``ε_{t+lag}`` over noise ``(T, ...)`` (zero mean, unit variance)."""
    x = noise.double()
    return float((x[:-lag] * x[lag:]).mean() / x.pow(2).mean())


def test_beta_0_is_white_noise_and_beta_2_has_the_closed_form_correlation():
    """One group, agents of β = 0 and β = 2 (fixed streams, 1,000 copies × 4 joints × 300 steps each): β = 0 has
    mean 0 and variance 1 at every step, no correlation between steps, joints or copies, and a normal law's
    kurtosis; β = 2 has unit variance too and the lag-1 (and lag-10) correlation of ``sequence_correlation``."""
    group = BatchedPPO([colored(seed=0, beta=0.0), colored(seed=1, beta=2.0)])
    head = group.policy.head
    assert isinstance(head, ColoredGaussianHead)
    T, copies = group.horizon, 1_000
    noise = head.episode_noise([torch.Generator().manual_seed(s) for s in (11, 12)], copies, T)
    assert noise.shape == (T, 2, copies, 4) and noise.dtype == torch.float32
    white, red = noise[:, 0].double(), noise[:, 1].double()
    samples = copies * 4  # per step
    assert float(white.mean(dim=(1, 2)).abs().max()) < 5 / samples**0.5
    assert float((white.var(dim=(1, 2)) - 1).abs().max()) < 5 * (2 / samples) ** 0.5
    for lag in (1, 2, 5):
        assert abs(lag_correlation(white, lag)) < 5 / (samples * (T - lag)) ** 0.5, lag
    flat = white.reshape(T * copies, 4)
    assert float((torch.corrcoef(flat.T) - torch.eye(4)).abs().max()) < 5 / flat.shape[0] ** 0.5  # joints
    assert abs(float((white[:, 0] * white[:, 1]).mean())) < 5 / (T * 4) ** 0.5  # two copies
    kurtosis = float(white.pow(4).mean() / white.pow(2).mean() ** 2)
    assert abs(kurtosis - 3) < 0.05
    assert float((red.var(dim=(1, 2)) - 1).abs().mean()) < 0.05  # unit variance per step (on average over steps)
    correlation = sequence_correlation(2.0, T)
    assert correlation[1] > 0.9
    for lag in (1, 10):
        assert abs(lag_correlation(red, lag) - correlation[lag]) < 0.02, lag
    group.close()


# ---- (4) the noise restarts at every episode start -------------------------------------------------


def test_every_rollout_and_evaluation_round_starts_new_sequences():
    """Rollouts are one episode per copy: each starts new sequences (the next draws of the agent's noise stream,
    the sequence from its first step), and ``ε_t`` is ``(u_t − μ(s_t))/σ`` of the stored actions. A stochastic
    evaluation (on the training copies, reaching) draws its own from the evaluation stream, one per round, and
    leaves the training noise as it was."""
    configs = [colored(seed=2, std=0.6, beta=2.0), colored(seed=5, std=1.0, beta=1.0)]
    group, plain = BatchedPPO(configs), BatchedPPO(configs)
    head = group.policy.head
    assert isinstance(head, ColoredGaussianHead)
    T, E = group.horizon, group.copies
    replicas = [torch.Generator().manual_seed(int(g.initial_seed())) for g in group.noise_streams]
    rollouts = []
    for _ in range(2):
        rollout = group.collect_rollout()
        with torch.no_grad():
            mean = group.policy.policy_net(rollout.obs.movedim(0, 1).reshape(2, T * E, -1)).view(2, T, E, -1)
        executed = (rollout.actions - mean.movedim(1, 0)) / head.log_std.exp()
        assert torch.allclose(executed, head.episode_noise(replicas, E, T), atol=1e-5)
        rollouts.append(executed)
    assert not torch.allclose(rollouts[0], rollouts[1], atol=0.1)  # the second episode: new sequences
    # an evaluation between rollouts does not change the training noise or copies
    plain.collect_rollout()
    plain.collect_rollout()
    group.evaluate(3, False, [0, 1])  # 2 copies per agent, 2 rounds: each a new episode with its own sequences
    after = [g.collect_rollout() for g in (group, plain)]
    assert torch.equal(after[0].actions, after[1].actions) and torch.equal(after[0].rewards, after[1].rewards)
    for g in (group, plain):
        g.close()


def test_stochastic_evaluations_draw_from_the_evaluation_stream_and_deterministic_ones_draw_none():
    group = BatchedPPO([colored(seed=2, beta=2.0)])
    stochastic = [group.evaluate(3, False, [9])[0] for _ in range(2)]
    assert stochastic[0] == stochastic[1]  # the same evaluation seed: the same sequences
    assert group.evaluate(3, False, [10])[0] != stochastic[0]
    assert group.evaluate(3, True, [9])[0] == group.evaluate(3, True, [10])[0]
    group.close()


def test_a_rollout_must_start_every_copys_episode():
    group = BatchedPPO([colored()])
    group.episode_starts[0, 1] = 0.0
    with pytest.raises(TaskexpError, match="every copy must start one"):
        group.collect_rollout()
    group.close()


def test_the_seeded_generator_is_colorednoises_draw_from_torchs_global_stream():
    """``ColoredNoise`` without an ``rng`` (SB3) and ``torch_seeded_generator`` of a generator in the same state
    give the same sequences: the batched trainer's draws are the SB3 trainer's given the same stream."""
    from taskexp.exploration.colored import ColoredNoise

    torch.manual_seed(3)
    noise = ColoredNoise(1.0, 3, 2, 50)
    ours = colored_sequences(1.0, (3, 2, 50), torch_seeded_generator(torch.Generator().manual_seed(3)))
    assert np.array_equal(noise.sequences, ours)
