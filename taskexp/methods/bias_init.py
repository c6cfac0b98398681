"""TSB's initial bias distribution, derived from each environment's goal region (thesis §5.3, §5.3.2, Fig. 5.7).

The thesis initialises the bias policy "such that its mean is at the center of the shelf,
and two times its standard deviation covers all expected goal positions" (well-informed);
the shifted initialisation moves the centre "to the edge of the shelf", the large-variance
one doubles the standard deviation. No numbers are given, so they are derived here from the
goal regions our environments sample from (numbers per environment in ``docs/tsb.md``):

* :func:`goal_region`: the bounding box of the goals, its centre and the covering radius
  ``R`` (the largest distance of a goal from the centre);
* ``well-informed``: ``x_prior`` = centre, ``σ = R / 2`` (the ball of radius 2σ around the
  centre contains every goal);
* ``shifted``: ``x_prior`` moved from the centre along the bounding box's longest axis (the
  first of equally long ones) to the region's boundary (the centre of that face, on the
  positive side), same σ;
* ``wide``: ``x_prior`` = centre, ``σ = R`` (twice the well-informed σ).

"Two times its standard deviation covers all expected goal positions" has a second reading
(``--bias-sigma half-extent``, spec A5): ``2σ`` = half the extent of the goal region's largest
dimension, a smaller σ where the region is not a ball (v1 shelf: 0.15 instead of 0.20 m). The
default is the covering reading, the only one under which 2σ literally covers every goal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from taskexp.envs import get_env_spec
from taskexp.errors import ConfigError, TaskexpError

#: ``--bias-init`` values (thesis §5.3.2: well-informed, shifted, large variance).
BIAS_INITS = ("well-informed", "shifted", "wide")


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


@dataclass(frozen=True)
class BiasPrior:
    """The initial bias distribution ``N(x_prior, σ² I)`` (thesis §5.2.1: g starts at 0, so μ = x_prior).

    :param name: the ``--bias-init`` value it was derived for.
    :param centre: ``x_prior``, shape ``(m,)``.
    :param sigma: the initial standard deviation σ.
    """

    name: str
    centre: np.ndarray
    sigma: float


def _ball(description: str, centre, radius: float) -> GoalRegion:
    centre = np.asarray(centre, dtype=float)
    return GoalRegion(description, centre - radius, centre + radius, centre, float(radius))


def _box_union(description: str, boxes: list[tuple[np.ndarray, np.ndarray]]) -> GoalRegion:
    low = np.min([lo for lo, _ in boxes], axis=0)
    high = np.max([hi for _, hi in boxes], axis=0)
    centre = (low + high) / 2
    # The farthest point of a box from any point is one of its corners.
    corners = np.array([np.where(np.array(bits) == 1, hi, lo) for lo, hi in boxes
                        for bits in np.ndindex(*(2,) * len(low))])
    radius = float(np.linalg.norm(corners - centre, axis=-1).max())
    return GoalRegion(description, low, high, centre, radius, tuple(boxes))


def _planar_region() -> GoalRegion:
    from taskexp.envs.planar import DEFAULT_LINK_LENGTHS

    reach = float(sum(DEFAULT_LINK_LENGTHS))  # goals are uniform over the disc the arm reaches (sample_goal)
    return _ball(f"planar-reach: disc of radius {reach:g} (the arm's reach) around the base", (0.0, 0.0), reach)


def _reach_region(version: int) -> GoalRegion:
    from taskexp.envs.tiago.geometry import reach_goal_region

    ball = reach_goal_region(version)
    return _ball(f"tiago-reach v{version}: reach_goal_region({version}) ball", ball.centre, ball.radius)


def _shelf_region(version: int) -> GoalRegion:
    from taskexp.envs.tiago.geometry import shelf_geometry

    union = shelf_geometry(version).goal_region()
    boxes = [(np.asarray(box.low, dtype=float), np.asarray(box.high, dtype=float)) for box in union.boxes]
    return _box_union(f"tiago-shelf v{version}: shelf_geometry({version}).goal_region(), the compartments "
                      "less their goal margins", boxes)


def _arm_region(version: int) -> GoalRegion:
    raise TaskexpError("the goal region of env reach depends on its robot: name the env with it (reach[panda])")


def arm_reach_region(env: str) -> GoalRegion:
    """The goal ball of ``reach`` on a robot (:func:`taskexp.envs.env_id` ``reach[panda]``; docs/arms.md)."""
    from taskexp.envs import split_env_id
    from taskexp.envs.tiago.arm import derived_goal_ball
    from taskexp.envs.tiago.geometry import Ball
    from taskexp.robots.profile import arm_profile

    _, robot, ee_link = split_env_id(env)
    if robot is None:
        return _arm_region(0)
    profile = arm_profile(robot, ee_link)
    ball = Ball(*profile.goal_ball) if profile.goal_ball is not None else derived_goal_ball(profile)[0]
    rule = "the thesis' tiago-reach-v1 ball" if profile.goal_ball is not None else "derived from its workspace"
    return _ball(f"reach on {robot}: goal ball {rule} (docs/arms.md)", ball.centre, ball.radius)


#: Tasks (:attr:`EnvSpec.task`) whose goal region is known, with the function that derives it from the
#: geometry of the environment's version (``reach``: from its robot, :func:`arm_reach_region`).
GOAL_REGIONS: dict[str, Callable[[int], GoalRegion]] = {
    "planar-reach": lambda version: _planar_region(),
    "tiago-reach": _reach_region,
    "tiago-shelf": _shelf_region,
    "reach": _arm_region,
}


def goal_region(env: str) -> GoalRegion:
    """The goal region of environment ``env`` (one-line error for environments without one)."""
    spec = get_env_spec(env)
    if spec.task not in GOAL_REGIONS:
        raise TaskexpError(f"no goal region known for env {env!r} (TSB runs on the tasks: {', '.join(GOAL_REGIONS)})")
    if spec.robots:
        return arm_reach_region(env)
    return GOAL_REGIONS[spec.task](spec.version)


def check_bias_init(value) -> str:
    """``value`` if it names a bias initialisation, else a :class:`ConfigError` for ``bias_init``."""
    if value not in BIAS_INITS:
        raise ConfigError("bias_init", f"must be one of {', '.join(BIAS_INITS)}, got {value!r}")
    return value


#: Readings of "2σ covers all expected goal positions" (module docstring); ``covering`` is the default.
BIAS_SIGMAS = ("covering", "half-extent")


def check_bias_sigma(value) -> str | None:
    """The canonical ``bias_sigma``: ``None`` for the default reading (``covering``), else ``half-extent``."""
    if value is not None and value not in BIAS_SIGMAS:
        raise ConfigError("bias_sigma", f"must be one of {', '.join(BIAS_SIGMAS)}, got {value!r}")
    return None if value in (None, BIAS_SIGMAS[0]) else value


def bias_prior(env: str, init: str = "well-informed", sigma_reading: str | None = None) -> BiasPrior:
    """The initial bias distribution of TSB on ``env`` for the initialisation ``init`` and the σ reading
    ``sigma_reading`` (:data:`BIAS_SIGMAS`; ``None``: covering) (module docstring)."""
    region = goal_region(env)
    reading = check_bias_sigma(sigma_reading) or BIAS_SIGMAS[0]
    sigma = region.radius / 2 if reading == "covering" else float(np.max(region.high - region.low)) / 4
    if check_bias_init(init) == "wide":
        return BiasPrior(init, region.centre.copy(), 2 * sigma)
    centre = region.centre.copy()
    if init == "shifted":
        axis = int(np.argmax(np.round(region.high - region.low, 9)))  # the first of equally long axes
        centre[axis] = region.high[axis]
    return BiasPrior(init, centre, sigma)
