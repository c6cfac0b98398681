"""Random but plausible SB3 rollout data for the update-equivalence tests of the batched trainer
(tests/test_batched_trainer.py, tests/test_batched_colored.py): a module beside the tests, which pytest puts on
the path."""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3 import PPO

from taskexp.envs import get_env_spec


def random_observations(env: str, space, rng: np.random.Generator, count: int) -> np.ndarray:
    """Plausible observations: sin/cos of random angles (planar), else uniform in the observation box
    (TIAGo: joint angles within their limits, the shelf's goal within its region); entries beyond the
    environment's (the residual methods' base action) uniform in their box."""
    if get_env_spec(env).observation != "sincos":
        return rng.uniform(space.low, space.high, (count, *space.shape)).astype(np.float32)
    q = rng.uniform(-np.pi, np.pi, (count, 4))
    extra = rng.uniform(space.low[8:], space.high[8:], (count, space.shape[0] - 8))
    return np.concatenate([np.sin(q), np.cos(q), extra], -1).astype(np.float32)


def fill_rollout_buffer(model: PPO, env: str, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random but plausible rollout data (observations as :func:`random_observations`, actions around the
    policy's mean, old log-probabilities a little off so that the ratio clips); returns copies of the arrays."""
    buffer, steps, envs = model.rollout_buffer, model.n_steps, model.n_envs
    buffer.reset()
    for t in range(steps):
        obs = random_observations(env, model.observation_space, rng, envs)
        with torch.no_grad():
            actions = model.policy.get_distribution(torch.from_numpy(obs)).get_actions().numpy()
            values, log_prob, _ = model.policy.evaluate_actions(torch.from_numpy(obs), torch.from_numpy(actions))
        rewards = (rng.uniform(size=envs) < 0.3).astype(np.float32)
        buffer.add(obs, actions, rewards, np.full(envs, float(t == 0), np.float32), values.flatten(),
                   log_prob + torch.from_numpy(rng.normal(0, 0.3, envs).astype(np.float32)))
    buffer.compute_returns_and_advantage(torch.from_numpy(rng.normal(size=envs).astype(np.float32)),
                                         np.ones(envs, dtype=bool))

    def flat(x: np.ndarray) -> np.ndarray:  # SB3's swap_and_flatten: (steps, envs, ...) -> (envs·steps, ...)
        return x.swapaxes(0, 1).reshape(steps * envs, *x.shape[2:]).copy()

    return {name: flat(getattr(buffer, name)) for name in ("observations", "actions", "log_probs", "advantages",
                                                           "returns")}
