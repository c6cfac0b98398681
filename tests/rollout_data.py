"""Random but plausible SB3 rollout data for the update-equivalence tests of the batched trainer
(tests/test_batched_trainer.py, tests/test_batched_colored.py, tests/test_batched_gsde.py): a module beside the
tests, which pytest puts on the path."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from stable_baselines3 import PPO

from taskexp.agents.config import RunConfig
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


def assert_one_update_is_sb3s(model: PPO, group, data: dict[str, np.ndarray], monkeypatch) -> dict[str, torch.Tensor]:
    """Runs SB3's ``model.train()`` and one batched ``ppo_update`` of agent 0 of ``group`` (holding ``model``'s
    weights) on the same ``data`` in the same minibatch order, and asserts the same parameters after (1e-5).

    :return: SB3's parameters before the update.
    """
    from taskexp.trainers.batched import Batch, ppo_update

    hp = group.configs[0].hyperparameters
    before = {name: tensor.clone() for name, tensor in model.policy.state_dict().items()}
    rng = np.random.default_rng(8)
    permutations = [rng.permutation(len(data["actions"])) for _ in range(hp.n_epochs)]
    pending = iter(permutations)
    monkeypatch.setattr(np.random, "permutation", lambda size: next(pending))
    model.train()
    obs, actions, log_probs, advantages, returns = (torch.from_numpy(data[name])[None] for name in (
        "observations", "actions", "log_probs", "advantages", "returns"))
    batch = Batch(obs, actions, log_probs, advantages, returns)
    orders = iter(torch.from_numpy(p)[None] for p in permutations)
    ppo_update(group.policy, group.optimizer, batch, hp, lambda: next(orders))
    ours, theirs = group.policy.sb3_state_dict(0), model.policy.state_dict()
    for name, tensor in theirs.items():
        assert torch.allclose(ours[name], tensor, atol=1e-5, rtol=0), (name, (ours[name] - tensor).abs().max())
    return before


def assert_noise_follows_the_seed(config: Callable[[int], RunConfig]) -> None:
    """Rollouts of single-agent groups of ``config(seed)``: the same actions for the same seed, others for
    another one (the noise comes from the agent's seed alone)."""
    from taskexp.trainers.batched import BatchedPPO

    groups = [BatchedPPO([config(seed)]) for seed in (7, 7, 8)]
    rollouts = [group.collect_rollout() for group in groups]
    assert torch.equal(rollouts[0].actions, rollouts[1].actions)
    assert not torch.equal(rollouts[2].actions, rollouts[0].actions)
    for group in groups:
        group.close()


#: What a batched rollout stores beside SB3's ``RolloutBuffer``: (buffer field, rollout field, tolerance).
ROLLOUT_FIELDS = [("observations", "obs", 1e-5), ("actions", "actions", 1e-5), ("log_probs", "log_probs", 1e-4),
                  ("values", "values", 1e-5), ("rewards", "rewards", 1e-5)]


def rollout_differences(buffer, rollout) -> dict[str, tuple[torch.Tensor, float]]:
    """``|ours − SB3's|`` of agent 0 of a batched ``rollout`` against SB3's ``buffer``, per field, with its
    tolerance (:data:`ROLLOUT_FIELDS`)."""
    return {theirs: ((getattr(rollout, ours)[:, 0] - torch.from_numpy(getattr(buffer, theirs))).abs(), atol)
            for theirs, ours, atol in ROLLOUT_FIELDS}
