"""PPO's loss (Schulman et al. 2017) as our runs optimise it: one function for the batched trainer
(:mod:`taskexp.trainers.batched.ppo`) and for TSB's adapted update (:class:`~taskexp.methods.tsb_sb3.TSBPPO`).

SB3's conventions (``PPO.train``, no value clipping): advantages normalised over the minibatch,
``L = L_clip + c_ent·L_ent + c_vf·L_vf`` with ``L_clip = −mean min(Â ρ, Â clip(ρ, 1 ± ε))``,
``L_ent = −mean H`` and ``L_vf = mean (R − V)²``. Every mean runs over the last axis, so the same
function serves one agent's minibatch ``(B,)`` and S agents' ``(S, B)`` (each agent its own loss).
TSB multiplies each sample's ratio by its episode's bias ratio, each clipped on its own
(:func:`~taskexp.methods.tsb_objective.clipped_surrogate`).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from taskexp.methods.tsb_objective import clipped_surrogate


class PPOLoss(NamedTuple):
    """The loss and its terms, each reduced over the last axis (``(S,)`` for S agents, ``()`` for one)."""

    loss: torch.Tensor
    policy_loss: torch.Tensor
    value_loss: torch.Tensor
    entropy_loss: torch.Tensor | None  # −mean H, where the entropy was given
    log_ratio: torch.Tensor  # log ρ per sample (for the approximate KL)
    ratio: torch.Tensor  # ρ per sample (for the clip fraction)


def normalised(advantages: torch.Tensor) -> torch.Tensor:
    """``(Â − mean Â) / (std Â + 1e-8)`` over the last axis (SB3's ``normalize_advantage``; one sample: unchanged)."""
    if advantages.shape[-1] <= 1:
        return advantages
    return (advantages - advantages.mean(-1, keepdim=True)) / (advantages.std(-1, keepdim=True) + 1e-8)


def ppo_loss(log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor, values: torch.Tensor,
             returns: torch.Tensor, clip_range: float, vf_coef: float, entropy: torch.Tensor | None = None,
             ent_coef: float = 0.0, normalize_advantage: bool = True,
             bias_ratio: torch.Tensor | None = None) -> PPOLoss:
    """PPO's clipped-surrogate, value and entropy loss of a minibatch (SB3's ``PPO.train``).

    :param log_prob: ``log π_θ(a|s)`` of the minibatch's actions under the current policy, ``(..., B)``.
    :param old_log_prob: ``log π_old(a|s)`` stored by the rollout, ``(..., B)``.
    :param advantages: ``Â``, ``(..., B)`` (normalised here if ``normalize_advantage``).
    :param values: ``V_θ(s)``, ``(..., B)``.
    :param returns: the TD(λ) returns ``R``, ``(..., B)``.
    :param clip_range: ε of the ratio (of each ratio, with ``bias_ratio``).
    :param vf_coef: ``c_vf``.
    :param entropy: ``H(π_θ(·|s))``, ``(..., B)``, or ``None``; its term enters the loss only where
        ``ent_coef ≠ 0`` (it is needed for the statistics otherwise).
    :param ent_coef: ``c_ent``.
    :param normalize_advantage: normalise ``Â`` over the last axis (SB3's default).
    :param bias_ratio: TSB: ``ρ^φ`` of each sample's episode, ``(..., B)``; the surrogate is then
        :func:`~taskexp.methods.tsb_objective.clipped_surrogate`.
    :return: :class:`PPOLoss`.
    """
    if normalize_advantage:
        advantages = normalised(advantages)
    log_ratio = log_prob - old_log_prob
    ratio = torch.exp(log_ratio)
    if bias_ratio is None:
        objective = torch.min(advantages * ratio, advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range))
    else:
        objective = clipped_surrogate(ratio, bias_ratio, advantages, clip_range)
    policy_loss = -objective.mean(-1)
    value_loss = (returns - values).pow(2).mean(-1)
    entropy_loss = None if entropy is None else -entropy.mean(-1)
    if entropy_loss is not None and ent_coef != 0:
        loss = policy_loss + ent_coef * entropy_loss + vf_coef * value_loss
    else:
        loss = policy_loss + vf_coef * value_loss
    return PPOLoss(loss, policy_loss, value_loss, entropy_loss, log_ratio, ratio)
