"""Policy evaluation: success, performance and action norm (thesis §4.6.3, Tables 4.1–4.3).

* **success**: the mean undiscounted return over the evaluation episodes is at least 100;
* **performance**: the mean discounted return (the task's γ);
* **RMS action norm**: ``√(mean ‖u‖²)`` over all evaluation steps, of the actions sent to the
  environment (after clipping to the action box); for residual methods (RRL, TSB) the
  environment wrapper's ``executed_actions``, ``u = a + b``, not the policy's residual ``a``.

The stochastic evaluation samples actions as the policy explores; the deterministic one
uses the mean action. Sampling uses its own seed inside ``torch.random.fork_rng`` so an
evaluation neither depends on nor disturbs the training random stream.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

SUCCESS_RETURN = 100.0


@dataclass(frozen=True)
class Evaluation:
    """Metrics of one evaluation."""

    mode: str
    episodes: int
    mean_return: float
    performance: float
    success: bool
    rms_action_norm: float

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate_policy(policy, vec_env, episodes: int, horizon: int, gamma: float, deterministic: bool,
                    seed: int, on_step: Callable[[np.ndarray, np.ndarray], None] | None = None) -> Evaluation:
    """Run ``episodes`` episodes of ``horizon`` steps on a vectorised env whose copies start together.

    :param policy: an SB3 policy (``predict(obs, deterministic=...)``).
    :param vec_env: SB3 VecEnv; its copies run in lock-step, so ``ceil(episodes / num_envs)``
        rounds of ``horizon`` steps cover all episodes (extra copies are discarded).
    :param on_step: called after every step with the policy's (clipped) actions and the actions sent
        (``executed_actions`` of residual methods, else the same); it observes only
        (:mod:`taskexp.agents.action_norms`).
    """
    import torch

    rounds = -(-episodes // vec_env.num_envs)
    returns, discounted, squared_norms = [], [], []
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        for _ in range(rounds):
            obs = vec_env.reset()
            episode_return = np.zeros(vec_env.num_envs)
            episode_discounted = np.zeros(vec_env.num_envs)
            for t in range(horizon):
                actions, _ = policy.predict(obs, deterministic=deterministic)
                obs, rewards, _, _ = vec_env.step(actions)
                executed = getattr(vec_env, "executed_actions", actions)  # residual methods send u = a + b
                if on_step is not None:
                    on_step(actions, executed)
                episode_return += rewards
                episode_discounted += gamma**t * rewards
                squared_norms.append(np.sum(np.asarray(executed, dtype=float) ** 2, axis=-1))
            returns.append(episode_return)
            discounted.append(episode_discounted)
    episode_returns = np.concatenate(returns)[:episodes]
    episode_performances = np.concatenate(discounted)[:episodes]
    norms = np.stack(squared_norms).reshape(rounds * horizon, -1)
    return Evaluation(
        mode="deterministic" if deterministic else "stochastic",
        episodes=episodes,
        mean_return=float(episode_returns.mean()),
        performance=float(episode_performances.mean()),
        success=bool(episode_returns.mean() >= SUCCESS_RETURN),
        rms_action_norm=float(np.sqrt(norms.mean())),
    )
