"""The goal-reaching Jacobian controller of RRL and TSB, ``b = G·J_0(q)† d(x, q)`` (thesis §5.2.1, §5.3).

* direction ``d(x, q) = x − f(q)``, norm-clipped to length ≤ 1 (spec [T2], :func:`task_direction`),
* ``b = J_0(q)† d`` with the Jacobian method of power 0, ``J_0† = V P Uᵀ`` (spec [T3], :func:`base_action`),
* the gain G (``--controller-gain``, :data:`CONTROLLER_GAIN`): not in the thesis (G = 1), a labelled deviation.

RRL aims it at the goal, TSB at the episode's bias sample; both execute ``u = a + b``
(:mod:`taskexp.methods.residual`). Light: numpy and the Jacobian methods only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from taskexp.errors import ConfigError
from taskexp.kinematics.jacobian_methods import JacobianMethod
from taskexp.methods.base import Option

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


#: ``controller_gain`` of ``rrl`` and ``tsb`` (``None``: the thesis' G = 1; labelled ``gain 3`` otherwise).
CONTROLLER_GAIN = Option(
    "controller_gain", float, None, check_controller_gain,
    "gain G of the base action, u = a + G·b (a deviation: the thesis has none, G = 1)",
    lambda gain: "" if gain is None else f"gain {gain:g}", shown_default="1")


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
