"""``tsb``: Task Space Biasing, a learned per-episode task-space bias plus a local residual policy (thesis §5.2).

* Bias policy (§5.2.1, spec [T1]): at the start of every episode ``x ~ φ(x|c) = N(μ(c), σ² I)``
  with ``μ(c) = x_prior + g(c)``, ``g`` affine (spec A4) and σ one learnable scalar.
* Bias action (spec [T2], [T3]): ``b = J_0(q)† d(x, q)`` every step
  (:func:`taskexp.methods.controller.base_action`), executed ``u = a + b``.
* Local policy (spec [T4]): ``a ~ π(a | q, c, b)``, a diagonal Gaussian; the critic sees ``[q, c]`` (A1).
* Update (§5.2.2, spec [T7], [T8]): the adapted surrogate with the local and the per-episode
  bias ratio clipped separately at ε = 0.1 (:func:`~taskexp.methods.tsb_objective.clipped_surrogate`),
  entropy bonus on the local policy only (A3).

Options ``bias_init`` (``--bias-init``): ``well-informed`` (default), ``shifted`` or ``wide``, and
``bias_sigma`` (:mod:`taskexp.methods.bias_init`); ``controller_gain`` as RRL's. The SB3 pieces are in
:mod:`taskexp.methods.tsb_sb3`.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Any

from taskexp.envs import goal_region_tasks
from taskexp.errors import TaskexpError
from taskexp.methods.base import Method
from taskexp.methods.bias_init import BIAS_INIT, BIAS_SIGMA, bias_prior
from taskexp.methods.controller import CONTROLLER_GAIN
from taskexp.methods.tsb_objective import TSB_CLIP, clipped_surrogate


class TSBMethod(Method):
    """TSB: ``u = a + J_0(q)† d(x, q)``, ``x ~ N(x_prior + g(c), σ² I)`` once per episode."""

    name = "tsb"
    label = "TSB"
    help = ("Task Space Biasing: a learned per-episode task-space target x ~ N(x_prior + g(c), σ²I) "
            "drives b = J0(q)† d(x, q), plus a PPO residual (--bias-init)")
    declared_options = (BIAS_INIT, BIAS_SIGMA, CONTROLLER_GAIN)
    #: The batched trainer runs TSB (the residual wrapper around its group environment, the bias drawn per
    #: copy at each rollout's start); the stored TSB runs are SB3 runs, so SB3 stays the default.
    batched_head = "gaussian-bias"
    batched_default = False

    def check_env(self, spec) -> None:
        if spec.goal_region is None:
            raise TaskexpError(f"method tsb needs the goal region of env {spec.name} for its bias initialisation "
                               f"(known for the tasks: {', '.join(goal_region_tasks())})")

    def hyperparameters(self, defaults):
        """The environment's defaults with each ratio clipped at ε = 0.1 (Table A.12)."""
        return replace(defaults, clip_range=TSB_CLIP)

    def wrap_env(self, vec_env, config):
        from taskexp.methods.residual import ResidualVecEnv

        return ResidualVecEnv.for_run(vec_env, config, targets=None)  # targets: drawn by the algorithm / evaluation

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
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


__all__ = ["TSB_CLIP", "TSBMethod", "clipped_surrogate"]
