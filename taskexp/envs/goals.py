"""Where each environment's goals are drawn from, summarised as TSB's bias initialisation needs it.

Every :class:`~taskexp.envs.EnvSpec` with a goal region names one of the functions below as its
:attr:`~taskexp.envs.EnvSpec.goal_region` (``module:function``, called with the spec); what is derived from
the region (``x_prior`` and σ of each ``--bias-init``) is :mod:`taskexp.methods.bias_init`'s. NumPy only:
each function imports the geometry of its environment when called.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from taskexp.errors import TaskexpError

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.envs import EnvSpec


@dataclass(frozen=True)
class GoalRegion:
    """Where an environment's goals are drawn from, as far as the bias initialisation needs it.

    :param description: one line naming the region and its source.
    :param low: lower corner of the bounding box, shape ``(m,)``.
    :param high: upper corner of the bounding box, shape ``(m,)``.
    :param centre: centre of the bounding box, shape ``(m,)``.
    :param radius: largest distance of a goal from ``centre``.
    :param boxes: the boxes whose union is the region (``(low, high)`` pairs), for pictures; empty for balls.
    """

    description: str
    low: np.ndarray
    high: np.ndarray
    centre: np.ndarray
    radius: float
    boxes: tuple[tuple[np.ndarray, np.ndarray], ...] = ()


def ball_region(description: str, centre: Sequence[float] | np.ndarray, radius: float) -> GoalRegion:
    """The region of goals in a ball.

    :param description: as :attr:`GoalRegion.description`.
    :param centre: the ball's centre, shape ``(m,)``.
    :param radius: the ball's radius.
    """
    centre = np.asarray(centre, dtype=float)
    return GoalRegion(description, centre - radius, centre + radius, centre, float(radius))


def box_union_region(description: str, boxes: Sequence[tuple[np.ndarray, np.ndarray]]) -> GoalRegion:
    """The region of goals in a union of boxes: its bounding box and the largest distance of a corner from
    the bounding box's centre (the farthest point of a box from any point is one of its corners).

    :param description: as :attr:`GoalRegion.description`.
    :param boxes: ``(low, high)`` corners of each box, shapes ``(m,)``.
    """
    low = np.min([lo for lo, _ in boxes], axis=0)
    high = np.max([hi for _, hi in boxes], axis=0)
    centre = (low + high) / 2
    corners = np.array([np.where(np.array(bits) == 1, hi, lo) for lo, hi in boxes
                        for bits in np.ndindex(*(2,) * len(low))])
    radius = float(np.linalg.norm(corners - centre, axis=-1).max())
    return GoalRegion(description, low, high, centre, radius, tuple(boxes))


def planar_region(spec: EnvSpec) -> GoalRegion:
    """``planar-reach``: goals are uniform over the disc the arm reaches (``PlanarReachEnv.sample_goal``).

    :param spec: the environment.
    """
    from taskexp.envs.planar import DEFAULT_LINK_LENGTHS

    reach = float(sum(DEFAULT_LINK_LENGTHS))
    return ball_region(f"planar-reach: disc of radius {reach:g} (the arm's reach) around the base", (0.0, 0.0), reach)


def tiago_reach_region(spec: EnvSpec) -> GoalRegion:
    """TIAGo reaching: the goal ball of the spec's version (:func:`~taskexp.envs.tiago.geometry.reach_goal_region`).

    :param spec: the environment.
    """
    from taskexp.envs.tiago.geometry import reach_goal_region

    ball = reach_goal_region(spec.version)
    return ball_region(f"tiago-reach v{spec.version}: reach_goal_region({spec.version}) ball", ball.centre,
                       ball.radius)


def tiago_shelf_region(spec: EnvSpec) -> GoalRegion:
    """The shelf: the compartments of the spec's version less their goal margins.

    :param spec: the environment.
    """
    from taskexp.envs.tiago.geometry import shelf_geometry

    union = shelf_geometry(spec.version).goal_region()
    boxes = [(np.asarray(box.low, dtype=float), np.asarray(box.high, dtype=float)) for box in union.boxes]
    return box_union_region(f"tiago-shelf v{spec.version}: shelf_geometry({spec.version}).goal_region(), the "
                            "compartments less their goal margins", boxes)


def arm_reach_region(spec: EnvSpec) -> GoalRegion:
    """``reach`` on a robot (:func:`taskexp.envs.env_id` ``reach[panda]``; docs/arms.md): the robot's goal ball
    (the thesis' tiago-reach-v1 ball for ``tiago``), else one derived from its workspace.

    :param spec: the environment with its robot (:func:`taskexp.envs.get_env_spec` of the env id).
    """
    if not spec.robot:
        raise TaskexpError(f"the goal region of env {spec.name} depends on its robot: name the env with it "
                           f"({spec.name}[panda])")
    from taskexp.envs.tiago.arm import derived_goal_ball
    from taskexp.envs.tiago.geometry import Ball
    from taskexp.robots.profile import arm_profile

    profile = arm_profile(spec.robot, spec.kwargs.get("ee_link"))
    ball = Ball(*profile.goal_ball) if profile.goal_ball is not None else derived_goal_ball(profile)[0]
    rule = "the thesis' tiago-reach-v1 ball" if profile.goal_ball is not None else "derived from its workspace"
    return ball_region(f"reach on {spec.robot}: goal ball {rule} (docs/arms.md)", ball.centre, ball.radius)
