"""The one layer the stacked agents are made of: a per-agent affine map whose bits do not depend on the group."""

from __future__ import annotations

import torch
from torch.nn.functional import pad


#: :func:`stacked_linear` pads an output width (other than 1) to a multiple of this (batch invariance).
OUTPUT_ALIGNMENT = 4


def stacked_linear(bias: torch.Tensor, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``x @ weight + bias`` per agent (``x (S, B, in)``, ``weight (S, in, out)``, ``bias (S, 1, out)``),
    with the same bits for an agent alone and at any place of any group, its gradients included.

    ``torch.baddbmm`` alone is not (measured, torch 2.13 / MKL 2024.2, docs/batched.md § Batch invariance):
    a width that is not a multiple of :data:`OUTPUT_ALIGNMENT` (TIAGo's 7 joints) rounds by the agent's
    place in the batch, so zero columns are appended and cut off again; width 1 (the value net) rounds
    differently for one agent than for several (a matrix-vector product), so a lone agent is computed
    as a batch of two copies of itself.

    :param bias: ``(S, 1, out)``.
    :param x: the inputs ``(S, B, in)``.
    :param weight: ``(S, in, out)``.
    :return: ``(S, B, out)``.
    """
    agents, width = x.shape[0], weight.shape[-1]
    if width == 1:
        if agents > 1:
            return torch.baddbmm(bias, x, weight)

        def pair(t: torch.Tensor) -> torch.Tensor:
            return t.expand(2, *t.shape[1:])

        return torch.baddbmm(pair(bias), pair(x), pair(weight))[:1]
    padding = -width % OUTPUT_ALIGNMENT
    if padding:
        return torch.baddbmm(pad(bias, (0, padding)), x, pad(weight, (0, padding)))[..., :width]
    return torch.baddbmm(bias, x, weight)
