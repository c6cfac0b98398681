"""Reaching on any serial arm from its URDF (issue 20, docs/arms.md): ``--env reach --robot NAME|PATH.urdf``.

:class:`ArmReachEnv` is :class:`~taskexp.envs.tiago.reach.TiagoReachEnv` (Table A.9's recipe: velocity
control, goal radius 0.1 m, a trial = one goal and one start, starts uniform over the central 80 % of joint
space and collision-free, self and floor collisions, gravity off) on the arm of an
:class:`~taskexp.robots.profile.ArmProfile`. The goal region is the profile's ball (TIAGo: the thesis'
ball of tiago-reach-v1, so ``--robot tiago`` is tiago-reach-v1 exactly), else :func:`derived_goal_ball`:

1. ``WORKSPACE_SAMPLES`` configurations uniform over the full joint ranges (``default_rng(0)``), the
   collision-free ones kept (PyBullet, clearance 0): their end-effector positions ``P``;
2. the shoulder ``s``: the origin of the chain's second joint at q = 0 (the first one's for a 1-joint arm);
   the reach ``R = max ‖p − s‖`` over ``P``;
3. candidate centres ``c = s + (f·R, 0, 0)`` for ``f`` in ``CENTRE_FRACTIONS`` (0.5 … 0.7 of the reach in
   front of the shoulder: +x of the root frame, the URDF convention for "forward"), at the shoulder's height;
   radius ``ρ = R / 4`` (the thesis' TIAGo ball: 0.2 m at 0.6 m in front), at most ``c_z − 0.1`` (10 cm
   above the floor);
4. check: each of ``CHECK_POINTS`` points of the ball (its centre, the 6 axis points of its surface and
   random points inside, ``default_rng(1)``) must be reached to 1 mm by a collision-free configuration
   (damped least squares from the ``NEAREST_STARTS`` = 16 nearest free samples, joint limits enforced); if
   one is not, ``ρ ← 0.8 ρ`` and check again (at most 10 times);
5. the goal ball is the candidate with the largest verified ``ρ`` (the first, i.e. nearest, of equal ones);
   none verified: an error.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from taskexp.envs.tiago.geometry import Ball
from taskexp.envs.tiago.reach import TiagoReachEnv
from taskexp.envs.tiago.sim import Camera, PhysicsSettings, TiagoSim
from taskexp.errors import TaskexpError
from taskexp.robots.profile import ArmProfile, arm_profile

WORKSPACE_SAMPLES = 4000
CHECK_POINTS = 64
FLOOR_MARGIN = 0.1
IK_TOLERANCE = 1e-3
NEAREST_STARTS = 16
CENTRE_FRACTIONS = (0.5, 0.55, 0.6, 0.65, 0.7)

_BALLS: dict[tuple[str, str, str], tuple[Ball, float]] = {}


def derived_goal_ball(profile: ArmProfile) -> tuple[Ball, float]:
    """``(goal ball, reach R)`` of the module docstring's rule (computed once per URDF content and end-effector)."""
    key = (str(profile.urdf_path), profile.sha256, profile.ee_link)
    if key not in _BALLS:
        _BALLS[key] = _derive(profile)
    return _BALLS[key]


def _derive(profile: ArmProfile) -> tuple[Ball, float]:
    robot = profile.robot()
    sim = TiagoSim(robot, 25.0, PhysicsSettings(25.0), model=profile)
    try:
        q = robot.sample_configurations(np.random.default_rng(0), WORKSPACE_SAMPLES, 1.0)
        free = q[[sim.configuration_is_free(row, 0.0) for row in q]]
        if len(free) < 10:
            raise TaskexpError(f"{profile.urdf_path}: only {len(free)} of {WORKSPACE_SAMPLES} random configurations "
                               "are free of collisions; no workspace to put goals in")
        points = robot.fk(free)
        frames = robot.frames(np.zeros(robot.n))
        shoulder = frames.joint_positions[min(1, robot.n - 1)]
        reach = float(np.linalg.norm(points - shoulder, axis=-1).max())
        best: tuple[float, np.ndarray] | None = None
        for fraction in CENTRE_FRACTIONS:
            centre = shoulder + np.array([fraction * reach, 0.0, 0.0])
            radius = min(reach / 4, float(centre[2]) - FLOOR_MARGIN)
            if radius <= 0:
                raise TaskexpError(f"{profile.urdf_path}: the shoulder is too low for a goal ball above the floor")
            for _ in range(10):
                if best is not None and radius <= best[0]:
                    break
                if _all_reached(sim, robot, free, points, centre, radius):
                    best = (radius, centre)
                    break
                radius *= 0.8
        if best is None:
            raise TaskexpError(f"{profile.urdf_path}: no goal ball in front of the arm whose points are all reachable")
        return Ball(tuple(float(v) for v in best[1]), float(best[0])), reach  # type: ignore[arg-type]
    finally:
        sim.close()


def _check_points(centre: np.ndarray, radius: float) -> np.ndarray:
    ball = Ball(tuple(centre), radius)
    rng = np.random.default_rng(1)
    axes = np.concatenate([np.eye(3), -np.eye(3)]) * radius * (1 - 1e-9)
    inside = [ball.sample(rng) for _ in range(CHECK_POINTS - 7)]
    return np.concatenate([centre[None], centre + axes, np.array(inside)])


def _all_reached(sim: TiagoSim, robot, free: np.ndarray, points: np.ndarray, centre: np.ndarray,
                 radius: float) -> bool:
    goals = _check_points(centre, radius)
    nearest = np.argsort(np.linalg.norm(points[None] - goals[:, None], axis=-1), axis=1)[:, :NEAREST_STARTS]
    solved = inverse_kinematics(robot, free[nearest], goals[:, None, :])  # all goals and starts in one batch
    reached = np.linalg.norm(robot.fk(solved) - goals[:, None, :], axis=-1) <= IK_TOLERANCE
    return all(any(sim.configuration_is_free(row, 0.0) for row in q[ok]) for q, ok in zip(solved, reached, strict=True))


def inverse_kinematics(robot, q0: np.ndarray, goal: np.ndarray, iterations: int = 200,
                       damping: float = 0.02) -> np.ndarray:
    """Damped least squares from each start ``q0`` ``(..., n)`` towards the positions ``goal`` (broadcast
    against ``(..., 3)``), inside the joint limits."""
    q = np.array(q0, dtype=float)
    lower, upper = robot.joint_limits.lower, robot.joint_limits.upper
    for _ in range(iterations):
        position, jacobian = robot.fk_and_jacobian(q)
        error = goal - position
        gram = jacobian @ jacobian.swapaxes(-1, -2) + damping**2 * np.eye(3)
        step = (jacobian.swapaxes(-1, -2) @ np.linalg.solve(gram, error[..., None]))[..., 0]
        q = np.clip(q + step, lower, upper)
    return q


class ArmReachEnv(TiagoReachEnv):
    """Reaching with any serial arm (docs/arms.md): TIAGo reaching's task on :func:`arm_profile` ``(robot, ee_link)``.

    Observation: the joint angles (``Box`` of the joint limits); action: joint velocities within the URDF's
    (or the profile's) velocity limits; reward +1 per step within ``goal_radius`` of the goal. Goal region:
    the profile's ball or :func:`derived_goal_ball`. ``control_frequency`` (25 Hz) is the control and physics
    rate (one physics step per control step, as TIAGo reaching); the horizon (500 steps) is the registration's
    ``max_episode_steps`` (``gymnasium.make(..., max_episode_steps=...)``).

    :param robot: ``panda``, ``kuka-iiwa``, ``tiago`` (robot v1) or a path to a ``.urdf``.
    :param ee_link: end-effector link (default: the arm's, or the unambiguous chain end of a URDF).
    :param goal_region: a :class:`Ball` replacing the derived one.
    :param control_frequency: control rate in Hz.
    """

    def __init__(self, robot: str = "panda", ee_link: str | None = None, goal_region: Ball | None = None,
                 control_frequency: float = 25.0, **kwargs: Any):
        profile = arm_profile(robot, ee_link)
        if not np.isfinite(control_frequency) or control_frequency <= 0:
            raise TaskexpError(f"control_frequency must be a positive number of Hz, got {control_frequency!r}")
        self.control_frequency = float(control_frequency)  # type: ignore[misc]
        self.default_physics_frequency = float(control_frequency)  # type: ignore[misc]
        if goal_region is None and profile.goal_ball is not None:
            goal_region = Ball(*profile.goal_ball)
        if goal_region is None:
            goal_region, reach = derived_goal_ball(profile)
        else:
            reach = 2.0 * float(np.linalg.norm(np.asarray(goal_region.centre)))
        if profile.registry_name is None:  # (TIAGo keeps TiagoReachEnv's camera)
            self.camera = _camera(goal_region, reach)  # type: ignore[misc]
        self.arm = profile.name
        super().__init__(goal_region=goal_region, version=1, profile=profile, **kwargs)


def _camera(ball: Ball, reach: float) -> Camera:
    centre = np.asarray(ball.centre, dtype=float)
    target = np.array([centre[0] / 2, centre[1], max(centre[2] * 0.8, 0.3)])
    distance = 1.7 * max(reach, 0.6)
    eye = target + distance * np.array([0.35, -0.85, 0.4])
    return (tuple(eye.tolist()), tuple(target.tolist()), 45.0)
