"""SB3's ``PPO.train`` scalars (``train/*``) per agent, for ``--tensorboard`` (:mod:`taskexp.trainers.tensorboard`)."""

from __future__ import annotations

import numpy as np
import torch

from taskexp.methods.ppo_objective import PPOLoss
from taskexp.trainers.batched.heads import GaussianHead, Head


@torch.no_grad()
def record_minibatch(stats: dict[str, list], terms: PPOLoss, clip_range: float) -> None:
    """One minibatch's SB3 ``PPO.train`` statistics, each ``(S,)``, appended to ``stats`` (``approx_kl``: this
    epoch's approximate KL divergences, restarted by :func:`update_statistics` at every epoch's first minibatch).

    :param terms: the minibatch's :func:`~taskexp.methods.ppo_objective.ppo_loss` (with the entropy).
    :param clip_range: ε of the ratio (for the clip fraction).
    """
    assert terms.entropy_loss is not None  # asked for whenever statistics are
    stats.setdefault("policy_gradient_loss", []).append(terms.policy_loss.detach().numpy().copy())
    stats.setdefault("value_loss", []).append(terms.value_loss.detach().numpy().copy())
    stats.setdefault("entropy_loss", []).append(terms.entropy_loss.detach().numpy().copy())
    stats.setdefault("clip_fraction", []).append(((terms.ratio - 1).abs() > clip_range).float().mean(1).numpy().copy())
    log_ratio = terms.log_ratio
    stats.setdefault("approx_kl", []).append(((torch.exp(log_ratio) - 1) - log_ratio).mean(1).numpy().copy())
    stats["loss"] = [terms.loss.detach().numpy().copy()]


def _mean(rows: list[np.ndarray]) -> np.ndarray:
    """The mean of per-agent rows ``(S,)``, added one after the other (the same bits for any S)."""
    total = rows[0].astype(np.float64)
    for row in rows[1:]:
        total = total + row
    return total / len(rows)


def update_statistics(stats: dict[str, list], minibatches_per_epoch: int, values: torch.Tensor,
                      returns: torch.Tensor, head: Head) -> list[dict[str, float]]:
    """Per agent, the ``train/*`` scalars of one update as SB3's ``PPO.train`` logs them: means over every
    minibatch (``approx_kl``: over the last epoch's), the last minibatch's ``loss``, the explained variance of
    the rollout's values ``(T, S, E)`` for its ``returns``, and ``std`` for a Gaussian head (SB3's ``log_std``).
    Every agent's numbers are the same alone and in any group (docs/batched.md § Batch invariance).

    :param stats: what :func:`record_minibatch` gathered over the update.
    :param minibatches_per_epoch: minibatches of one epoch (``approx_kl`` is the last epoch's).
    :param values: the rollout's values ``(T, S, E)``.
    :param returns: the TD(λ) returns ``(T, S, E)``.
    :param head: the group's action distribution.
    """
    means = {name: _mean(stats[name])
             for name in ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction")}
    means["approx_kl"] = _mean(stats["approx_kl"][-minibatches_per_epoch:])
    means["loss"] = stats["loss"][-1]
    explained = []
    for s in range(values.shape[1]):  # one agent at a time: a reduction over (S, N) rounds by S
        agent_values, agent_returns = values[:, s].double().flatten(), returns[:, s].double().flatten()
        variance = agent_returns.var(unbiased=False)
        explained.append(float("nan") if variance == 0 else
                         float(1 - (agent_returns - agent_values).var(unbiased=False) / variance))
    means["explained_variance"] = np.array(explained)
    if isinstance(head, GaussianHead):  # gSDE's head is one too: SB3 logs exp(log_std).mean() of its matrix as well
        means["std"] = head.log_std.detach().exp().mean((1, 2)).numpy()
    return [{f"train/{name}": float(value[s]) for name, value in means.items()} for s in range(values.shape[1])]
