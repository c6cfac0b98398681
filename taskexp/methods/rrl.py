"""``rrl``: Residual Reinforcement Learning with the goal-reaching Jacobian controller (thesis §2.3, §5.3).

The executed action is ``u = a + b`` (Fig. 2.2): ``b`` is a fixed, deterministic base
controller and ``a`` the residual of a diagonal-Gaussian PPO policy (log-probabilities are
those of ``a``). As the base controller the thesis uses "the same Jacobian method as for
TSB" (§5.3, L1008), aimed at the true goal: ``b = J_0(q)† d(goal, q)``
(:func:`~taskexp.methods.controller.base_action`), recomputed every control step from the current
configuration. The environment wrapper, policy and training loop are shared with TSB
(:mod:`taskexp.methods.residual`); RRL is TSB with the bias target fixed to the goal and plain PPO's
single clipped ratio (ε = 0.2).
"""

from __future__ import annotations

from typing import Any

from taskexp.methods.base import Method
from taskexp.methods.controller import CONTROLLER_GAIN, base_action, task_direction


class RRLMethod(Method):
    """RRL: ``u = a + J_0(q)† d(goal, q)``, residual ``a`` from PPO's diagonal Gaussian (σ initialised to Std)."""

    name = "rrl"
    label = "RRL"
    help = "Residual RL: a PPO residual on top of the goal-reaching Jacobian controller b = J0(q)† d(goal, q)"
    declared_options = (CONTROLLER_GAIN,)
    #: The batched trainer runs RRL (:meth:`wrap_env` around its group environment) with PPO's Gaussian;
    #: the stored RRL runs are SB3 runs, so SB3 stays the default (``--trainer batched`` asks for it).
    batched_head = "gaussian"
    batched_default = False

    def wrap_env(self, vec_env, config):
        from taskexp.methods.residual import ResidualVecEnv

        return ResidualVecEnv.for_run(vec_env, config, targets=ResidualVecEnv.goal_targets)

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.methods.residual import ResidualPolicy

        return ResidualPolicy, dict(self.network(config), std=config.std)


__all__ = ["RRLMethod", "base_action", "task_direction"]
