"""TSB's clipped objective (thesis §5.2.2, spec [T7], [T8], A2): what :mod:`taskexp.methods.tsb` declares
(ε, :data:`TSB_CLIP`) and :mod:`taskexp.methods.tsb_sb3` optimises (:func:`clipped_surrogate`)."""

from __future__ import annotations

#: Clipping threshold of each of the two ratios (thesis §5.2.2: "ε = 0.1"; Table A.12: "0.1 · 0.1").
TSB_CLIP = 0.1


def clipped_surrogate(ratio_local, ratio_bias, advantages, clip: float = TSB_CLIP):
    """The TSB clipped objective per sample, before the mean (thesis §5.2.2, spec [T8], A2).

    ``min(ρ^π ρ^φ Â, clip(ρ^π, 1 ± ε) · clip(ρ^φ, 1 ± ε) · Â)``: the product of the
    separately clipped ratios, so the combined ratio of the clipped term stays in
    ``[(1 − ε)², (1 + ε)²]`` ("(1 − 0.1)² ≈ (1 − 0.2)"), and where only one ratio leaves its
    range the other still gets gradient through the clipped term.

    :param ratio_local: ``ρ^π_t = π(a_t|s_t, b_t) / π_old(a_t|s_t, b_t)``, shape ``(B,)``.
    :param ratio_bias: ``ρ^φ_{e(t)} = φ(x_e|c_e) / φ_old(x_e|c_e)`` of the episode of each sample, shape ``(B,)``.
    :param advantages: ``Â_t``, shape ``(B,)``.
    :param clip: ε of each ratio.
    :return: the objective to maximise, shape ``(B,)`` (torch tensors in, torch tensor out).
    """
    import torch

    unclipped = ratio_local * ratio_bias * advantages
    clipped = ratio_local.clamp(1 - clip, 1 + clip) * ratio_bias.clamp(1 - clip, 1 + clip) * advantages
    return torch.minimum(unclipped, clipped)
