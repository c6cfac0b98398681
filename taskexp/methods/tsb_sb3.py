"""Task Space Biasing on Stable-Baselines3: bias policy, rollout buffer and the adapted PPO update (thesis §5.2).

One code path for rollout and update, as for TAAS: :class:`TSBPolicy` holds both policies
(θ1: the local policy of :class:`~taskexp.methods.residual.ResidualPolicy`; θ2: the bias
network ``g`` and ``log σ``) and one optimizer over all parameters; rollouts and updates
evaluate the same :meth:`TSBPolicy.bias_distribution`.

Rollouts are exactly one episode per environment copy (the trainer runs ``n_steps`` equal to
the horizon with all copies starting together; :meth:`TSBPPO.collect_rollouts` checks it),
so the episode of a sample is its copy. At the start of each rollout ``x ~ φ_old(·|c)`` is
drawn per copy and stored with ``c`` and ``log φ_old(x|c)`` (:class:`TSBRolloutBuffer`); every
update step multiplies each sample's local ratio by its episode's bias ratio
(:func:`~taskexp.methods.tsb_objective.clipped_surrogate`). θ2 gets gradient only through
``log φ(x|c)`` (x and b are data), θ1 through ``log π(a_t|q_t, c, b_t)`` (spec §2.5).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from taskexp.errors import TaskexpError
from taskexp.methods.ppo_objective import ppo_loss
from taskexp.methods.residual import ResidualPolicy, ResidualVecEnv

#: Decimals of the positions stored in the ``bias`` result row (10 µm in the TIAGo tasks).
STORED_DECIMALS = 5

LOG_2PI = math.log(2 * math.pi)


class IsotropicGaussian:
    """``N(μ, σ² I_m)`` per batch entry with one scalar σ (thesis §5.2.1: "covariance ... σ² I").

    :param mean: ``μ``, shape ``(B, m)``.
    :param log_std: ``log σ``, a scalar tensor.
    """

    def __init__(self, mean: torch.Tensor, log_std: torch.Tensor):
        self.mean = mean
        self.log_std = log_std

    @property
    def dim(self) -> int:
        return self.mean.shape[-1]

    def log_prob(self, x: torch.Tensor) -> torch.Tensor:
        """``log φ(x) = −‖x − μ‖² / (2σ²) − m log σ − (m/2) log 2π``, shape ``(B,)``."""
        squared = ((x - self.mean) ** 2).sum(-1)
        return -0.5 * squared * torch.exp(-2 * self.log_std) - self.dim * (self.log_std + 0.5 * LOG_2PI)

    def entropy(self) -> torch.Tensor:
        """``(m/2)(1 + log 2π) + m log σ`` (eq. 3.2 with Σ = σ² I), shape ``(B,)``."""
        return (0.5 * self.dim * (1 + LOG_2PI) + self.dim * self.log_std).expand(self.mean.shape[:-1])

    def sample(self) -> torch.Tensor:
        """``x = μ + σ ε`` (no gradient: x is data for the update)."""
        with torch.no_grad():
            return self.mean + torch.exp(self.log_std) * torch.randn_like(self.mean)


class TSBPolicy(ResidualPolicy):
    """Local residual policy π_θ1 (:class:`ResidualPolicy`) plus the bias policy φ_θ2 (thesis §5.2.1).

    ``φ(x|c) = N(x_prior + g(c), σ² I)`` with the affine ``g(c) = W (c − x_prior) + w₀``
    (Table A.12: "no hidden layer"; spec A4: no output non-linearity). ``W`` and ``w₀`` start
    at 0, so ``μ = x_prior`` (§5.3); the context enters relative to ``x_prior``, which spans
    the same affine maps as ``W c + w₀`` and keeps the initial gradients of ``W`` of the
    goal region's size rather than of the distance to the world origin. ``log σ`` is one
    learnable scalar.

    :param x_prior: ``x_prior``, the initial centre (:mod:`taskexp.methods.bias_init`).
    :param bias_std: the initial σ.
    :param kwargs: :class:`ResidualPolicy` options (``std``, ``net_arch``, ...).
    """

    x_prior: torch.Tensor
    bias_net: nn.Linear
    bias_log_std: nn.Parameter

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule,
                 x_prior: Any = (0.0, 0.0, 0.0), bias_std: float = 1.0, **kwargs: Any):
        if not bias_std > 0:
            raise TaskexpError(f"bias standard deviation must be positive, got {bias_std}")
        self.prior_centre = np.asarray(x_prior, dtype=float)
        self.initial_bias_std = float(bias_std)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        """The bias parameters exist before the base class builds the optimizer over all parameters."""
        m = len(self.prior_centre)
        self.bias_net = nn.Linear(m, m)
        self.bias_log_std = nn.Parameter(torch.tensor(math.log(self.initial_bias_std), dtype=torch.float32))
        self.register_buffer("x_prior", torch.as_tensor(self.prior_centre, dtype=torch.float32))
        super()._build(lr_schedule)
        with torch.no_grad():  # after the Table A.8 initialisation of every linear layer: g ≡ 0
            self.bias_net.weight.zero_()
            self.bias_net.bias.zero_()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(x_prior=self.prior_centre.tolist(), bias_std=self.initial_bias_std)
        return data

    def bias_mean(self, contexts: torch.Tensor) -> torch.Tensor:
        """``μ(c) = x_prior + g(c)``, shape ``(B, m)``."""
        return self.x_prior + self.bias_net(contexts - self.x_prior)

    def bias_distribution(self, contexts: torch.Tensor) -> IsotropicGaussian:
        """``φ_θ2(·|c)`` for a batch of contexts ``(B, m)`` (the one place it is built)."""
        return IsotropicGaussian(self.bias_mean(contexts), self.bias_log_std)

    @property
    def bias_std(self) -> float:
        return float(self.bias_log_std.detach().exp())

    def sample_targets(self, contexts: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Targets for new episodes: ``x ~ φ(·|c)``, or ``μ(c)`` if ``deterministic`` (evaluation)."""
        with torch.no_grad():
            distribution = self.bias_distribution(torch.as_tensor(contexts, dtype=torch.float32))
            x = distribution.mean if deterministic else distribution.sample()
        return x.double().numpy()


class TSBRolloutBufferSamples(NamedTuple):
    """SB3's rollout samples plus the episode (= environment copy) of each sample."""

    observations: torch.Tensor
    actions: torch.Tensor
    old_values: torch.Tensor
    old_log_prob: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    episodes: torch.Tensor


class TSBRolloutBuffer(RolloutBuffer):
    """SB3's rollout buffer plus, per episode, the bias sample ``x``, its context ``c`` and ``log φ_old(x|c)``.

    One episode per copy: the episode index of step ``(t, i)`` is ``i``; it is flattened with
    the other per-step arrays, so minibatches carry it whatever SB3's layout.
    """

    def reset(self) -> None:
        super().reset()
        self.episode_index = np.broadcast_to(np.arange(self.n_envs), (self.buffer_size, self.n_envs)).copy()
        self.targets: torch.Tensor | None = None
        self.contexts: torch.Tensor | None = None
        self.bias_log_prob_old: torch.Tensor | None = None

    def set_episodes(self, targets: torch.Tensor, contexts: torch.Tensor, log_prob: torch.Tensor) -> None:
        """Store ``x``, ``c`` (``(E, m)``) and ``log φ_old(x|c)`` (``(E,)``) of the rollout's episodes."""
        if targets.shape[0] != self.n_envs:
            raise TaskexpError(f"one bias sample per episode and copy expected, got {targets.shape[0]} "
                               f"for {self.n_envs} copies")
        self.targets, self.contexts, self.bias_log_prob_old = targets, contexts, log_prob

    def get(self, batch_size: int | None = None) -> Iterator[TSBRolloutBufferSamples]:  # type: ignore[override]
        if not self.generator_ready:
            self.episode_index = self.swap_and_flatten(self.episode_index)
        yield from super().get(batch_size)  # type: ignore[misc]

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> TSBRolloutBufferSamples:  # type: ignore[override]
        samples = super()._get_samples(batch_inds, env)
        episodes = torch.as_tensor(self.episode_index[batch_inds].reshape(-1), device=self.device)
        return TSBRolloutBufferSamples(*samples, episodes=episodes)


class TSBPPO(PPO):
    """PPO with TSB's per-episode bias policy and the adapted, separately clipped surrogate (thesis §5.2.2).

    ``clip_range`` is ε of each ratio (0.1). Needs a :class:`ResidualVecEnv` without a target
    rule (targets are drawn here) and rollouts of one episode per copy. ``clip_range_vf`` and
    ``target_kl`` are not supported (the thesis uses neither).

    :ivar bias_history: per rollout: ``step`` (environment steps before it), ``sigma``, and per
        episode the bias mean ``μ(c)``, the goal ``c`` and the sample ``x`` (:meth:`bias_row`).
    """

    policy: TSBPolicy
    rollout_buffer: TSBRolloutBuffer

    def __init__(self, policy, env, **kwargs: Any):
        kwargs.setdefault("rollout_buffer_class", TSBRolloutBuffer)
        if kwargs.get("clip_range_vf") is not None or kwargs.get("target_kl") is not None:
            raise TaskexpError("TSB supports neither clip_range_vf nor target_kl")
        super().__init__(policy, env, **kwargs)
        self.bias_history: list[dict[str, Any]] = []

    def _residual_env(self, env) -> ResidualVecEnv:
        if not isinstance(env, ResidualVecEnv) or env.target_fn is not None:
            raise TaskexpError("TSB trains on a ResidualVecEnv whose bias targets it sets itself (targets=None)")
        return env

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        """Draw ``x ~ φ_old(·|c)`` for every copy's episode, then SB3's rollout of exactly that episode."""
        residual_env = self._residual_env(env)
        if not residual_env.at_episode_start:
            raise TaskexpError("TSB rollouts must start with every copy at the start of an episode")
        start = self.num_timesteps
        contexts = torch.as_tensor(residual_env.contexts, dtype=torch.float32)
        with torch.no_grad():
            distribution = self.policy.bias_distribution(contexts)
            targets = distribution.sample()
            log_prob = distribution.log_prob(targets)
        self._last_obs = residual_env.retarget(targets.double().numpy())
        if not super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps):
            return False
        if not residual_env.at_episode_start:
            raise TaskexpError(f"TSB rollouts must hold exactly one episode per copy; {n_rollout_steps} steps "
                               "ended inside an episode")
        rollout_buffer.set_episodes(targets, contexts, log_prob)
        self.bias_history.append({"step": start, "sigma": self.policy.bias_std, "mean": distribution.mean.numpy(),
                                  "goal": contexts.numpy(), "sample": targets.numpy()})
        return True

    def train(self) -> None:
        """10 epochs of the TSB objective ``L^CLIP + β H(π) − c_v L^V`` over minibatches (spec [T8], A3): PPO's loss
        (:func:`~taskexp.methods.ppo_objective.ppo_loss`, as the batched trainer's) with each sample's ratio times
        its episode's separately clipped bias ratio."""
        policy, buffer = self.policy, self.rollout_buffer
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        if buffer.targets is None or buffer.contexts is None or buffer.bias_log_prob_old is None:
            raise TaskexpError("TSB update without the rollout's bias samples")
        log: dict[str, list[float]] = {key: [] for key in
                                       ("policy", "value", "entropy", "clipped_local", "clipped_bias")}
        for _ in range(self.n_epochs):
            for batch in buffer.get(self.batch_size):  # TSBRolloutBufferSamples
                values, log_prob, entropy = policy.evaluate_actions(batch.observations, batch.actions)
                bias_log_prob = policy.bias_distribution(buffer.contexts).log_prob(buffer.targets)
                ratio_bias = torch.exp(bias_log_prob - buffer.bias_log_prob_old)[batch.episodes]
                # the local policy's entropy only (spec A3)
                terms = ppo_loss(log_prob, batch.old_log_prob, batch.advantages, values.flatten(), batch.returns, clip,
                                 self.vf_coef, entropy, self.ent_coef, self.normalize_advantage, bias_ratio=ratio_bias)
                policy.optimizer.zero_grad()
                terms.loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
                assert terms.entropy_loss is not None  # SB3's policies return the entropy
                log["policy"].append(terms.policy_loss.item())
                log["value"].append(terms.value_loss.item())
                log["entropy"].append(terms.entropy_loss.item())
                log["clipped_local"].append(((terms.ratio - 1).abs() > clip).float().mean().item())
                log["clipped_bias"].append(((ratio_bias - 1).abs() > clip).float().mean().item())
            self._n_updates += 1
        for key, values_logged in log.items():
            self.logger.record(f"train/{key}", float(np.mean(values_logged)))
        self.logger.record("train/bias_std", policy.bias_std)

    def bias_row(self) -> dict[str, Any]:
        """The ``bias`` result row (storage format in ``docs/tsb.md``): one entry per update and the final φ."""
        policy = self.policy
        return bias_row(self.bias_history, int(self.n_envs), policy.prior_centre, policy.initial_bias_std,
                        policy.bias_net.weight.detach(), policy.bias_net.bias.detach(), policy.bias_std)


def bias_row(history: list[dict[str, Any]], episodes: int, x_prior: np.ndarray, initial_sigma: float,
             weight: torch.Tensor, offset: torch.Tensor, sigma: float) -> dict[str, Any]:
    """The ``bias`` result row of one run (storage format in ``docs/tsb.md``; the SB3 and the batched trainer's).

    :param history: per rollout ``step``, ``sigma`` and per episode ``mean``, ``goal``, ``sample`` (arrays ``(E, m)``).
    :param episodes: episodes per rollout (the copies E).
    :param x_prior: the initial centre; ``initial_sigma``: the initial σ.
    :param weight: the final ``W`` ``(m, m)``; ``offset``: the final ``w₀`` ``(m,)``; ``sigma``: the final σ.
    """
    def stacked(key: str) -> list:
        return np.round(np.stack([entry[key] for entry in history]), STORED_DECIMALS).tolist() if history else []

    return {
        "step": [int(entry["step"]) for entry in history],
        "sigma": [float(entry["sigma"]) for entry in history],
        "mean": stacked("mean"),
        "goal": stacked("goal"),
        "sample": stacked("sample"),
        "episodes": episodes,
        "x_prior": np.asarray(x_prior).tolist(),
        "initial_sigma": initial_sigma,
        "final_weight": weight.double().numpy().tolist(),
        "final_offset": offset.double().numpy().tolist(),
        "final_sigma": sigma,
    }
