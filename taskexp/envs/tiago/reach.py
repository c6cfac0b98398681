"""TIAGo reaching (thesis §4.6, Fig. 4.4b, Table A.9)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from taskexp.envs.tiago.base import TiagoEnv
from taskexp.envs.tiago.geometry import Ball, StaticBox, reach_goal_region


class TiagoReachEnv(TiagoEnv):
    """TIAGo reaching (thesis Fig. 4.4b, Table A.9).

    ## Description

    The 7-DoF arm of a TIAGo-like robot shall bring its end-effector (the ``arm_tool_link``
    origin) into a ball of radius 0.1 m around a goal and keep it there. Collisions with
    itself, the torso, the mobile base and the floor are simulated; gravity is off.

    ## Action Space

    ``Box(-a, a, (7,), float32)``: joint velocity commands in rad/s at 25 Hz with
    ``a = [0.975, 0.975, 1.175, 1.175, 0.975, 0.88, 0.88]``; larger commands are clipped,
    and commands that would leave a joint range are clipped to stop at the limit.

    ## Observation Space

    ``Box(lower, upper, (7,), float32)``: the joint angles in rad, with the thesis limits
    ``lower = [-1.17, -1.17, -0.78, -0.39, -2.09, -1.41, -2.09]``,
    ``upper = [1.57, 1.57, 3.92, 2.35, 2.09, 1.41, 2.09]``.

    ## Rewards

    +1 for every step that ends with the end-effector within 0.1 m of the goal, else 0
    (discount 0.99 in the thesis).

    ## Starting State

    A *trial* is fixed by the seed of the first ``reset(seed=...)``: the goal uniform in the
    ball :data:`~taskexp.envs.tiago.geometry.REACH_GOAL_REGION` (centre (0.6, −0.25, 0.85) m,
    radius 0.2 m, world = ``base_footprint`` frame) and the start configuration uniform over
    the central 80 % of each joint range (collision-free draws only). Later ``reset()`` calls
    without a seed restart the same trial (thesis §4.6: goal and start are sampled once at the
    beginning of training); a new seed or ``options={"new_trial": True}`` starts a new trial.
    ``options={"goal": xyz, "q0": q}`` replaces the trial's goal and/or start (an override
    becomes part of the trial, as in the planar environment).

    ## Episode End

    No termination; truncation after 500 steps through the ``max_episode_steps`` of the
    registration (``gymnasium.make("taskexp/TiagoReach-v0")``).

    ## Arguments

    ``goal_radius`` (0.1), ``goal_region`` (a :class:`~taskexp.envs.tiago.geometry.Ball`),
    ``physics_frequency`` (25 Hz: one physics step per control step), ``motor_force``
    (500 N·m), ``solver_iterations`` (300), ``contact_erp`` (0.9), ``render_mode`` (``None``
    or ``"rgb_array"``), ``render_size``. ``info`` (reset and step) holds ``ee_position``
    (3,), ``goal`` (3,), ``q`` (7,), the end-effector's ``distance`` to the goal and
    ``in_goal``, as in the planar environment. ``env.unwrapped.robot`` is the
    :class:`~taskexp.robots.urdf.UrdfRobot` of the same URDF, ``env.unwrapped.sim`` the
    :class:`~taskexp.envs.tiago.sim.TiagoSim`.
    """

    control_frequency = 25.0
    default_physics_frequency = 25.0
    camera = ((-0.9, -1.7, 1.7), (0.3, -0.25, 0.75), 45.0)

    def __init__(self, goal_region: Ball | None = None, version: int = 0, **kwargs):
        self.goal_region = reach_goal_region(version) if goal_region is None else goal_region
        self._trial: tuple[np.ndarray, np.ndarray] | None = None
        super().__init__(version=version, **kwargs)

    def _obstacles(self) -> Sequence[StaticBox]:
        return ()

    def _observation_space(self) -> spaces.Box:
        low, high = self.robot.joint_limits.lower, self.robot.joint_limits.upper
        return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

    def observe(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The joint angles (the goal is part of the trial, not of the observation)."""
        return np.asarray(q).astype(np.float32)

    def _episode_start(self, seeded: bool, options: dict) -> tuple[np.ndarray, np.ndarray]:
        if seeded or self._trial is None or options.get("new_trial", False):
            goal = self.goal_region.sample(self.np_random)
            self._trial = (self._sample_start_configuration(self.np_random), goal)
        q0, goal = self._override(*self._trial, options)
        self._trial = (q0, goal)
        return q0.copy(), goal.copy()
