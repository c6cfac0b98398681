"""``rrl``: Residual Reinforcement Learning with the goal-reaching Jacobian controller (thesis §2.3, §5.3).

The executed action is ``u = a + b`` (Fig. 2.2): ``b`` is a fixed, deterministic base
controller and ``a`` the residual of a diagonal-Gaussian PPO policy (log-probabilities are
those of ``a``). As the base controller the thesis uses "the same Jacobian method as for
TSB" (§5.3, L1008), aimed at the true goal:

* direction ``d(x, q) = x − f(q)``, norm-clipped to length ≤ 1 (spec [T2]),
* ``b = J_0(q)† d`` with the Jacobian method of power 0, ``J_0† = V P Uᵀ`` (spec [T3]),

recomputed every control step from the current configuration. The environment wrapper,
policy and training loop are shared with TSB (:mod:`taskexp.methods.residual`); RRL is TSB
with the bias target fixed to the goal and plain PPO's single clipped ratio (ε = 0.2).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from taskexp.errors import ConfigError
from taskexp.kinematics.jacobian_methods import JacobianMethod
from taskexp.methods.base import Method

#: Largest length of the task-space direction d (thesis §5.2.1: "a maximum norm of 1").
MAX_DIRECTION_NORM = 1.0

#: Largest base-action gain accepted (``--controller-gain``; ours: beyond 10 every joint command saturates).
MAX_CONTROLLER_GAIN = 10.0


def check_controller_gain(value: Any) -> float | None:
    """The canonical ``controller_gain``: ``None`` for the thesis' controller (G = 1 or not given), else G.

    The gain is *not* in the thesis (``u = a + b``, §2.3, §5.2.1); ``u = a + G·b`` is a labelled deviation
    for the shelf ablations (docs/tsb.md). Refused: anything but a finite number in (0, 10].
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= MAX_CONTROLLER_GAIN:
        raise ConfigError("controller_gain", f"must be a number in (0, {MAX_CONTROLLER_GAIN:g}], got {value!r}")
    return None if float(value) == 1.0 else float(value)


def gain_label(options: dict[str, Any]) -> str:
    """``", gain 3"`` where a run deviates from the thesis' controller, else ``""``."""
    gain = options.get("controller_gain")
    return "" if gain is None else f", gain {gain:g}"


def task_direction(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``d(x, q)`` of thesis §5.2.1 (spec [T2]): ``x − f(q)``, scaled to length 1 where it is longer.

    :param position: end-effector positions ``f(q)``, shape ``(B, m)``.
    :param target: task-space targets ``x``, shape ``(B, m)``.
    :return: directions of shape ``(B, m)`` and length ``≤ 1``.
    """
    error = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    length = np.linalg.norm(error, axis=-1, keepdims=True)
    return error / np.maximum(length / MAX_DIRECTION_NORM, 1.0)


def base_action(robot, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The goal-reaching Jacobian controller ``b = J_0(q)† d(goal, q)`` (thesis §5.2.1, spec [T2], [T3]).

    ``J_0† = V P Uᵀ`` from the eSVD ``J = U S Pᵀ Vᵀ`` (Definition 1 with p = 0), so
    ``‖b‖ = ‖d‖ ≤ 1`` and the task-space velocity is ``J b = U S Uᵀ d``: the end-effector
    moves toward the target along the manipulability ellipsoid, without the pseudo-inverse's
    blow-up at singularities. Batched: no per-sample loop.

    :param robot: a :class:`~taskexp.robots.base.Robot` (``fk``, ``jacobian``).
    :param q: joint configurations, shape ``(B, n)``.
    :param goal: task-space targets (the goal for RRL, the bias sample x for TSB), shape ``(B, m)``.
    :return: base actions ``b`` in joint space, shape ``(B, n)``.
    """
    q = np.asarray(q, dtype=float)
    both = getattr(robot, "fk_and_jacobian", None)  # URDF robots: one pass along the chain
    position, jacobian = both(q) if both is not None else (robot.fk(q), robot.jacobian(q))
    return JacobianMethod(jacobian, power=0.0).apply(task_direction(position, goal))


class RRLMethod(Method):
    """RRL: ``u = a + J_0(q)† d(goal, q)``, residual ``a`` from PPO's diagonal Gaussian (σ initialised to Std)."""

    name = "rrl"
    help = "Residual RL: a PPO residual on top of the goal-reaching Jacobian controller b = J0(q)† d(goal, q)"
    defaults: ClassVar[dict[str, Any]] = {"controller_gain": None}

    def check_options(self, options: dict[str, Any]) -> None:
        options["controller_gain"] = check_controller_gain(options["controller_gain"])

    def describe(self, options: dict[str, Any]) -> str:
        return "RRL" + gain_label(options)

    def wrap_env(self, vec_env, config):
        from taskexp.methods.residual import ResidualVecEnv

        return ResidualVecEnv.for_run(vec_env, config, targets=ResidualVecEnv.goal_targets)

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.methods.residual import ResidualPolicy

        return ResidualPolicy, dict(self.network(config), std=config.std)
