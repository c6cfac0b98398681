"""The Stable-Baselines3 pieces of ``--method colored`` (:mod:`taskexp.methods.colored`).

* :class:`ColoredNoiseVecEnv`: wraps an environment and owns its :class:`~taskexp.exploration.colored.ColoredNoise`
  (one sequence per copy and joint); it draws a copy's new sequence whenever that copy's episode starts
  (``reset()``, and the automatic reset of a copy that is done).
* :class:`ColoredGaussianDistribution`: SB3's diagonal Gaussian whose :meth:`sample` executes
  ``u_t = μ(s_t) + σ ⊙ ε_t`` with ``ε_t`` the current step of the bound noise (white noise when none is bound).
  ``log_prob`` is SB3's, the per-step density of ``N(μ(s_t), diag σ²)`` at the executed action: the
  correlation between steps is ignored in the likelihood, as in Hollenstein et al.'s code.
* :class:`ColoredNoisePolicy`: :class:`~taskexp.taas.policy.UniformInitPolicy` (the thesis network) with that
  distribution; :meth:`ColoredNoisePolicy.use_noise` binds the noise of the environment it acts in.
* :class:`ColoredPPO`: PPO that binds the training environment's noise before every rollout (the method's
  ``prepare_evaluation`` binds the evaluation environment's before an evaluation).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from taskexp.errors import TaskexpError
from taskexp.exploration.colored import ColoredNoise
from taskexp.taas.policy import UniformInitPolicy


class ColoredNoiseVecEnv(VecEnvWrapper):
    """An environment with its copies' colored noise: new sequences of ``length`` steps at every episode start.

    :param rng: the noise's random stream (``None``: torch's global stream, :class:`ColoredNoise`).
    """

    def __init__(self, venv: VecEnv, beta: float, length: int, rng: np.random.Generator | None = None):
        super().__init__(venv)
        shape = venv.action_space.shape
        if shape is None or len(shape) != 1:
            raise TaskexpError(f"colored noise needs a flat Box action space, got {venv.action_space}")
        self.colored_noise = ColoredNoise(beta, venv.num_envs, shape[0], length, rng)

    def reset(self):
        obs = self.venv.reset()
        self.colored_noise.reset()
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.colored_noise.reset(np.asarray(dones, dtype=bool))  # (done copies were reset by the VecEnv)
        return obs, rewards, dones, infos


class ColoredGaussianDistribution(DiagGaussianDistribution):
    """``N(μ, diag σ²)`` per step, sampled as ``μ + σ ⊙ ε_t`` with ``ε_t`` from the bound :class:`ColoredNoise`."""

    def __init__(self, action_dim: int):
        super().__init__(action_dim)
        self.noise: ColoredNoise | None = None

    def sample(self) -> torch.Tensor:
        if self.noise is None:
            return super().sample()
        mean, std = self.distribution.mean, self.distribution.stddev
        if mean.shape != (self.noise.copies, self.noise.dim):
            raise TaskexpError(f"colored noise of {self.noise.copies} copies cannot act on a batch of shape "
                               f"{tuple(mean.shape)}")
        eps = torch.as_tensor(self.noise.step(), dtype=mean.dtype, device=mean.device)
        return mean + std * eps


class ColoredNoisePolicy(UniformInitPolicy):
    """The thesis' actor-critic (:class:`UniformInitPolicy`) with :class:`ColoredGaussianDistribution`."""

    def _build(self, lr_schedule: Schedule) -> None:
        if self.use_sde:
            raise TaskexpError("ColoredNoisePolicy does not support gSDE (use --method gsde)")
        self.action_dist = ColoredGaussianDistribution(int(np.prod(self.action_space.shape)))  # type: ignore[arg-type]
        super()._build(lr_schedule)

    def use_noise(self, noise: ColoredNoise | None) -> None:
        """Sample from ``noise`` from now on (``None``: white noise, SB3's own sampling)."""
        dist = self.action_dist
        assert isinstance(dist, ColoredGaussianDistribution)
        dist.noise = noise


class ColoredPPO(PPO):
    """PPO whose rollouts use the colored noise of the environment they are collected in."""

    def collect_rollouts(self, env: VecEnv, *args: Any, **kwargs: Any) -> bool:
        noise = getattr(env, "colored_noise", None)
        if noise is None:
            raise TaskexpError("ColoredPPO needs an environment wrapped in ColoredNoiseVecEnv")
        policy = self.policy
        assert isinstance(policy, ColoredNoisePolicy)
        policy.use_noise(noise)
        return super().collect_rollouts(env, *args, **kwargs)
