"""PPO for S agents at once, top to bottom: rollout, GAE, update (CleanRL's ``ppo_continuous_action.py``).

Exactly the semantics of our Stable-Baselines3 runs (:mod:`taskexp.trainers.sb3`; thesis Tables A.8,
A.10, A.12), every tensor with a leading agent axis S. Paper symbols: T the horizon, E the copies per
agent (``episodes_per_update``), ``γ`` ``gamma``, ``λ`` ``gae_lambda``, ``ε`` ``clip_range``.

1. *Rollout* (:func:`collect_rollout`): the S × E copies step in lock-step for one horizon; actions
   ``u ~ π_θs(·|o)`` are sent clipped to the action box, their (unclipped) log-probabilities and the
   values ``V(o)`` stored; a truncated step's reward gets ``+ γ V(o_terminal)`` (SB3's time-limit
   bootstrapping).
2. *GAE* (:func:`returns_and_advantages`): SB3's ``RolloutBuffer.compute_returns_and_advantage``.
3. *Update* (:func:`ppo_update`): ``n_epochs`` passes over each agent's own shuffled minibatches; agent
   s's loss is :func:`~taskexp.methods.ppo_objective.ppo_loss` over its minibatch, its gradient clipped
   to norm ``max_grad_norm`` over its own parameters, then one Adam step (SB3's ``eps``). Summing the S
   losses before ``backward`` gives every agent exactly its own gradient.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch

from taskexp.hyperparameters import PPOHyperparameters
from taskexp.errors import TaskexpError
from taskexp.methods.ppo_objective import ppo_loss
from taskexp.trainers.batched.heads import BiasedGaussianHead, BiasEpisodes, Head, HeldNoise
from taskexp.trainers.batched.policy import BatchedPolicy
from taskexp.trainers.batched.statistics import record_minibatch

#: SB3's PPO defaults our runs use (``vf_coef``; Adam's ``eps`` from ``ActorCriticPolicy``).
VALUE_COEFFICIENT = 0.5
ADAM_EPS = 1e-5


# ------------------------------------------------------------------------------------------------- 1. rollout


@dataclass
class Rollout:
    """One rollout of S agents × E copies × T steps, time-major ``(T, S, E, ...)``."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor  # with time-limit bootstrapping
    episode_starts: torch.Tensor
    env_rewards: np.ndarray  # (T, S, E) as the environment gave them (training-episode curve)
    last_values: torch.Tensor  # (S, E): V of the observation after the last step
    last_dones: torch.Tensor  # (S, E)


@torch.no_grad()
def collect_rollout(policy: BatchedPolicy, env, obs: torch.Tensor, episode_starts: torch.Tensor,
                    noise: torch.Tensor | HeldNoise, gamma: float,
                    clip: Callable[[torch.Tensor], np.ndarray]) -> tuple[Rollout, torch.Tensor, torch.Tensor]:
    """One horizon of every copy (SB3's ``collect_rollouts`` with ``n_steps`` = horizon).

    :param env: the group's vector environment of S·E copies (agent s: copies ``s·E … (s+1)·E − 1``).
    :param obs: the current observations ``(S, E, obs_dim)``.
    :param episode_starts: whether each copy starts an episode now, ``(S, E)``.
    :param noise: standard-normal draws ``(T, S, E, noise_dim)``, agent s's from its own stream (gSDE: its
        exploration matrices, :class:`~taskexp.trainers.batched.heads.HeldNoise`, indexed by t alike).
    :param gamma: γ of the time-limit bootstrapping.
    :param clip: actions ``(S, E, n)`` → what is sent, ``(S·E, n)`` clipped to the action box.
    :return: the rollout, the observations and episode starts after it.
    """
    T, (S, E) = len(noise), episode_starts.shape
    obs_buffer = torch.zeros(T, S, E, obs.shape[-1])
    actions = torch.zeros(T, S, E, env.action_space.shape[0])
    log_probs, values, rewards, starts = (torch.zeros(T, S, E) for _ in range(4))
    env_rewards = np.zeros((T, S, E), dtype=np.float32)
    for t in range(T):
        _, action, distribution = policy.act(obs, noise[t])
        value = policy.values(obs)
        log_prob = policy.head.log_prob(distribution, action)
        next_obs, reward, dones, infos = env.step(clip(action))
        reward_t = torch.from_numpy(reward).view(S, E)
        env_rewards[t] = reward.reshape(S, E)
        done_t = torch.from_numpy(dones).view(S, E)
        if dones.any():  # time-limit bootstrapping: r += γ V(terminal observation)
            terminal = next_obs.copy()
            for index in np.flatnonzero(dones):
                if infos[index].get("TimeLimit.truncated", False):
                    terminal[index] = infos[index]["terminal_observation"]
            truncated = torch.tensor([info.get("TimeLimit.truncated", False) for info in infos]).view(S, E)
            terminal_values = policy.values(torch.from_numpy(terminal).view(S, E, -1))
            reward_t = torch.where(done_t & truncated, reward_t + gamma * terminal_values, reward_t)
        obs_buffer[t], actions[t], log_probs[t], values[t] = obs, action, log_prob, value
        rewards[t], starts[t] = reward_t, episode_starts
        obs = torch.from_numpy(next_obs).view(S, E, -1)
        episode_starts = done_t.float()
    if not bool(episode_starts.all()):
        raise TaskexpError("training-episode curve needs rollouts of exactly one episode per copy")
    return (Rollout(obs_buffer, actions, log_probs, values, rewards, starts, env_rewards, policy.values(obs),
                    episode_starts), obs, episode_starts)


# ------------------------------------------------------------------------------------------------- 2. GAE


def returns_and_advantages(rewards: torch.Tensor, values: torch.Tensor, episode_starts: torch.Tensor,
                           last_values: torch.Tensor, last_dones: torch.Tensor, gamma: float,
                           gae_lambda: float) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE(λ) advantages and TD(λ) returns (SB3's ``RolloutBuffer.compute_returns_and_advantage``).

    ``δ_t = r_t + γ V_{t+1} (1 − d_{t+1}) − V_t``, ``A_t = δ_t + γ λ (1 − d_{t+1}) A_{t+1}``,
    ``R_t = A_t + V_t``, where ``d_{t+1}`` is the episode start of step t + 1 (the last step
    uses ``last_dones`` and ``last_values``). Arrays are time-major ``(T, ...)``.

    ``δ`` and the factors ``γ λ (1 − d_{t+1})`` are computed for all steps at once, element-wise with the
    operations of SB3's loop in its order (the same bits as step by step); only the recursion loops over t.

    :return: ``(advantages, returns)``.
    """
    next_non_terminal = 1.0 - torch.cat([episode_starts[1:], last_dones.unsqueeze(0)])
    next_values = torch.cat([values[1:], last_values.unsqueeze(0)])
    deltas = rewards + gamma * next_values * next_non_terminal - values
    decays = gamma * gae_lambda * next_non_terminal
    advantages = torch.zeros_like(rewards)
    last_advantage = torch.zeros_like(last_values)
    for t in reversed(range(rewards.shape[0])):
        last_advantage = deltas[t] + decays[t] * last_advantage
        advantages[t] = last_advantage
    return advantages, advantages + values


# ------------------------------------------------------------------------------------------------- 3. update


@dataclass
class Batch:
    """Flattened training data of S agents, ``(S, N, ...)`` in SB3's order (copy-major: i = e·T + t).

    ``features``: the head's per-sample inputs (TAAS: joint angles), or ``None``. TSB: ``episodes``, each
    sample's episode (copy) ``(S, N)``, and ``bias``, the rollout's bias samples (per episode, not shuffled).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    old_log_probs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    features: torch.Tensor | None = None
    episodes: torch.Tensor | None = None
    bias: BiasEpisodes | None = None

    @classmethod
    def from_rollout(cls, rollout: Rollout, advantages: torch.Tensor, returns: torch.Tensor,
                     head: Head, bias: BiasEpisodes | None = None) -> Batch:
        """:param bias: TSB: the rollout's bias samples (the episode of sample e·T + t is copy e)."""
        def flat(x: torch.Tensor) -> torch.Tensor:  # (T, S, E, ...) -> (S, E·T, ...)
            x = x.movedim(0, 2)
            return x.reshape(x.shape[0], x.shape[1] * x.shape[2], *x.shape[3:]).contiguous()

        obs = flat(rollout.obs)
        episodes = None if bias is None else flat(torch.arange(rollout.obs.shape[2]).expand(*rollout.obs.shape[:3]))
        return cls(obs, flat(rollout.actions), flat(rollout.log_probs), flat(advantages), flat(returns),
                   head.features(obs), episodes, bias)

    def gather(self, order: torch.Tensor) -> Batch:
        """Each agent's samples in its own order ``order (S, N)``.

        A field ``(S, N, ...)`` is taken as rows of ``(S·N, ...)`` (``index_select``): a copy, so the same
        bits as ``x.gather(1, order)`` with the order expanded over the trailing axes, but several times
        faster on CPU where a sample has several entries (observations, actions); ``(S, N)`` fields keep
        ``gather``, faster there.
        """
        agents, samples = order.shape
        rows = (order + samples * torch.arange(agents).unsqueeze(1)).flatten()  # agent s's sample i: row s·N + i

        def take(x: torch.Tensor) -> torch.Tensor:
            if x.ndim == 2:
                return x.gather(1, order)
            return x.reshape(agents * samples, *x.shape[2:]).index_select(0, rows).view(x.shape)

        return Batch(take(self.obs), take(self.actions), take(self.old_log_probs), take(self.advantages),
                     take(self.returns), None if self.features is None else take(self.features),
                     None if self.episodes is None else take(self.episodes), self.bias)

    def slice(self, start: int, stop: int) -> Batch:
        return Batch(self.obs[:, start:stop], self.actions[:, start:stop], self.old_log_probs[:, start:stop],
                     self.advantages[:, start:stop], self.returns[:, start:stop],
                     None if self.features is None else self.features[:, start:stop],
                     None if self.episodes is None else self.episodes[:, start:stop], self.bias)


def ppo_update(policy: BatchedPolicy, optimizer: torch.optim.Optimizer, batch: Batch, hp: PPOHyperparameters,
               permutation: Callable[[], torch.Tensor], stats: dict[str, list] | None = None) -> None:
    """SB3's ``PPO.train()`` for S agents at once (no value clipping, no target KL: our settings).

    :param permutation: returns each agent's minibatch order for the next epoch, ``(S, N)``.
    :param stats: if given, filled with what SB3's ``PPO.train`` logs, per minibatch and agent
        (:func:`~taskexp.trainers.batched.statistics.update_statistics` reduces it); the update is the same.
    """
    samples = batch.advantages.shape[1]
    parameters = policy.parameters()
    for _ in range(hp.n_epochs):
        shuffled = batch.gather(permutation())  # every field gathered once per epoch
        for start in range(0, samples, hp.batch_size):
            minibatch = shuffled.slice(start, start + hp.batch_size)
            values, log_prob, entropy = policy.evaluate_actions(minibatch.obs, minibatch.actions, minibatch.features,
                                                                entropy=hp.ent_coef != 0 or stats is not None)
            bias_ratio = None if minibatch.bias is None or minibatch.episodes is None else \
                minibatch.bias.ratio(cast(BiasedGaussianHead, policy.head), minibatch.episodes)  # TSB: ρ^φ
            terms = ppo_loss(log_prob, minibatch.old_log_probs, minibatch.advantages, values, minibatch.returns,
                             hp.clip_range, VALUE_COEFFICIENT, entropy, hp.ent_coef, bias_ratio=bias_ratio)
            if stats is not None:
                record_minibatch(stats, terms, hp.clip_range)
            optimizer.zero_grad(set_to_none=False)
            terms.loss.sum().backward()  # agent s's parameters get exactly ∂L_s/∂θ_s
            clip_grad_norms_(parameters, hp.max_grad_norm)
            optimizer.step()


def clip_grad_norms_(parameters: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale each agent's gradient to norm at most ``max_norm`` (``torch.nn.utils.clip_grad_norm_``
    per agent: factor ``min(1, max_norm / (‖g_s‖ + 1e-6))``); returns the norms ``(S,)``.

    The parameters' squared norms are added one after the other (element-wise over the agents), not
    reduced over a stacked ``(parameters, S)`` tensor: that reduction associates differently for one
    agent than for several (docs/batched.md § Batch invariance).

    :param parameters: the stacked parameters, agent axis first.
    :param max_norm: the largest norm an agent's gradient keeps.
    """
    grads = [p.grad for p in parameters if p.grad is not None]
    squares = [g.pow(2).flatten(1).sum(1) for g in grads]  # each row on its own: the same for any S
    total = squares[0]
    for square in squares[1:]:
        total = total + square
    norms = total.sqrt()
    factor = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(factor.view(-1, *([1] * (g.ndim - 1))))
    return norms


def make_optimizer(parameters: list[torch.Tensor], learning_rate: float) -> torch.optim.Optimizer:
    """One Adam over the stacked parameters (element-wise: one Adam per agent), SB3's ``eps``.

    ``foreach``, not ``fused``: the fused CPU kernel computes the elements of a SIMD vector differently
    from the scalar tail, so an agent's update would depend on where its parameters lie in the stacked
    tensor (docs/batched.md § Batch invariance); the ``foreach`` kernels give every element the same bits.

    :param parameters: the stacked parameters (their gradients are created here, zero).
    :param learning_rate: Adam's step size.
    """
    for parameter in parameters:
        parameter.grad = torch.zeros_like(parameter)
    return torch.optim.Adam(parameters, lr=learning_rate, eps=ADAM_EPS, foreach=True)
