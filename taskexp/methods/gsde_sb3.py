"""The Stable-Baselines3 piece of ``--method gsde`` (:mod:`taskexp.methods.gsde`): resampling during evaluation.

SB3's PPO resamples the gSDE exploration matrices itself while it collects rollouts
(``OnPolicyAlgorithm.collect_rollouts``: at the rollout's start and every ``sde_sample_freq`` steps);
``policy.predict`` (our evaluations) never does. :class:`SDEResamplingVecEnv` does it for an evaluation: one
matrix per copy at every ``reset()`` and, with ``every > 0``, every ``every`` steps, for the policy bound to
it (``None``, the default and the training environment's: nothing, PPO resamples).
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper


class SDEResamplingVecEnv(VecEnvWrapper):
    """Resamples the bound policy's gSDE exploration matrices at episode starts and every ``every`` steps."""

    def __init__(self, venv: VecEnv, every: int):
        super().__init__(venv)
        self.every = int(every)
        self.policy: Any = None
        self.steps = 0

    def _resample(self) -> None:
        if self.policy is not None:
            self.policy.reset_noise(self.num_envs)

    def reset(self):
        obs = self.venv.reset()
        self.steps = 0
        self._resample()
        return obs

    def step_wait(self):
        result = self.venv.step_wait()
        self.steps += 1
        if self.every > 0 and self.steps % self.every == 0:
            self._resample()
        return result
