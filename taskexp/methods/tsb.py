"""``tsb``: Task Space Biasing, a learned per-episode task-space bias plus a local residual policy (thesis §5.2).

* Bias policy (§5.2.1, spec [T1]): at the start of every episode ``x ~ φ(x|c) = N(μ(c), σ² I)``
  with ``μ(c) = x_prior + g(c)``, ``g`` affine (spec A4) and σ one learnable scalar.
* Bias action (spec [T2], [T3]): ``b = J_0(q)† d(x, q)`` every step
  (:func:`taskexp.methods.rrl.base_action`), executed ``u = a + b``.
* Local policy (spec [T4]): ``a ~ π(a | q, c, b)``, a diagonal Gaussian; the critic sees ``[q, c]`` (A1).
* Update (§5.2.2, spec [T7], [T8]): the adapted surrogate with the local and the per-episode
  bias ratio clipped separately at ε = 0.1 (:func:`clipped_surrogate`), entropy bonus on the
  local policy only (A3).

Option ``bias_init`` (``--bias-init``): ``well-informed`` (default), ``shifted`` or ``wide``
(:mod:`taskexp.methods.bias_init`). The SB3 pieces are in :mod:`taskexp.methods.tsb_sb3`.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Any, ClassVar

from taskexp.errors import TaskexpError
from taskexp.methods.base import Method
from taskexp.methods.rrl import check_controller_gain, gain_label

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


class TSBMethod(Method):
    """TSB: ``u = a + J_0(q)† d(x, q)``, ``x ~ N(x_prior + g(c), σ² I)`` once per episode."""

    name = "tsb"
    help = ("Task Space Biasing: a learned per-episode task-space target x ~ N(x_prior + g(c), σ²I) "
            "drives b = J0(q)† d(x, q), plus a PPO residual (--bias-init)")
    defaults: ClassVar[dict[str, Any]] = {"bias_init": "well-informed", "controller_gain": None, "bias_sigma": None}

    def check_options(self, options: dict[str, Any]) -> None:
        from taskexp.methods.bias_init import check_bias_init, check_bias_sigma

        check_bias_init(options["bias_init"])
        options["bias_sigma"] = check_bias_sigma(options["bias_sigma"])
        options["controller_gain"] = check_controller_gain(options["controller_gain"])

    def check_env(self, spec) -> None:
        from taskexp.methods.bias_init import GOAL_REGIONS

        if spec.task not in GOAL_REGIONS:
            raise TaskexpError(f"method tsb needs the goal region of env {spec.name} for its bias initialisation "
                               f"(known for the tasks: {', '.join(GOAL_REGIONS)})")

    def hyperparameters(self, defaults):
        """The environment's defaults with each ratio clipped at ε = 0.1 (Table A.12)."""
        return replace(defaults, clip_range=TSB_CLIP)

    def wrap_env(self, vec_env, config):
        from taskexp.methods.residual import ResidualVecEnv

        return ResidualVecEnv.for_run(vec_env, config, targets=None)  # targets: drawn by the algorithm / evaluation

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.methods.bias_init import bias_prior
        from taskexp.methods.tsb_sb3 import TSBPolicy

        prior = bias_prior(config.env_id, config.bias_init, config.bias_sigma)
        return TSBPolicy, dict(self.network(config), std=config.std, x_prior=prior.centre.tolist(),
                               bias_std=prior.sigma)

    def algorithm(self) -> type:
        from taskexp.methods.tsb_sb3 import TSBPPO

        return TSBPPO

    def prepare_evaluation(self, vec_env, model, deterministic: bool) -> None:
        """Evaluation episodes draw ``x ~ φ(·|c)`` (stochastic) or use ``μ(c)`` (deterministic)."""
        vec_env.target_fn = partial(model.policy.sample_targets, deterministic=deterministic)

    def result_rows(self, model) -> list[tuple[str, dict]]:
        return [("bias", model.bias_row())]

    def describe(self, options: dict[str, Any]) -> str:
        sigma = "" if options.get("bias_sigma") is None else f", σ {options['bias_sigma']}"
        return f"TSB, {options['bias_init']}" + sigma + gain_label(options)
