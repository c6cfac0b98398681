"""TIAGo in front of a shelf (thesis §5.3, Fig. 5.1, Table A.11)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from taskexp.envs.tiago.base import TiagoEnv
from taskexp.envs.tiago.geometry import ShelfGeometry, StaticBox, shelf_geometry


class TiagoShelfEnv(TiagoEnv):
    """TIAGo in front of a shelf (thesis Fig. 5.1, §5.3, Table A.11).

    ## Description

    The same robot as :class:`~taskexp.envs.tiago.reach.TiagoReachEnv` stands in front of an
    open shelf (:class:`~taskexp.envs.tiago.geometry.ShelfGeometry`: two side walls, a back
    wall and three boards, static boxes that collide with the arm). The end-effector shall
    reach a ball of radius 0.1 m around a goal inside the shelf; the goal changes every
    episode and is observed.

    ## Action Space

    ``Box(-a, a, (7,), float32)``: joint velocity commands in rad/s at 100 Hz, with the
    limits of Table A.11 (those of the reaching task).

    ## Observation Space

    ``Box((7 + 3,), float32)``: the joint angles in rad (bounded by the joint limits)
    followed by the goal position in m (bounded by the goal region's bounding box).

    ## Rewards

    +1 for every step that ends with the end-effector within 0.1 m of the goal, else 0
    (discount 0.995 in the thesis).

    ## Starting State

    Every reset draws the goal uniformly over the shelf's goal region
    (:meth:`ShelfGeometry.goal_region`: both compartments, 5 cm away from boards, walls and
    the front plane) and the start configuration uniformly over the central 80 % of each
    joint range (collision-free draws only). ``options={"goal": xyz, "q0": q}`` fixes
    either for that episode.

    ## Episode End

    No termination; truncation after 500 steps (``max_episode_steps`` of the registration
    of ``taskexp/TiagoShelf-v0``).

    ## Arguments

    ``shelf`` (a :class:`ShelfGeometry`), ``goal_radius`` (0.1), ``physics_frequency``
    (100 Hz: one physics step per control step), ``motor_force`` (500 N·m),
    ``solver_iterations`` (300), ``contact_erp`` (0.9), ``render_mode``, ``render_size``.
    ``info`` holds ``ee_position``, ``goal``, ``q``, ``distance`` and ``in_goal`` (see the
    reaching task).
    """

    control_frequency = 100.0
    default_physics_frequency = 100.0
    camera = ((-0.9, -1.7, 1.8), (0.4, -0.25, 0.75), 45.0)

    def __init__(self, shelf: ShelfGeometry | None = None, version: int = 0, **kwargs):
        self.shelf = shelf_geometry(version) if shelf is None else shelf
        self.goal_region = self.shelf.goal_region()
        super().__init__(version=version, **kwargs)

    def _obstacles(self) -> Sequence[StaticBox]:
        return self.shelf.obstacles()

    def _observation_space(self) -> spaces.Box:
        low, high = self.goal_region.bounds
        limits = self.robot.joint_limits
        return spaces.Box(np.concatenate([limits.lower, low]).astype(np.float32),
                          np.concatenate([limits.upper, high]).astype(np.float32), dtype=np.float32)

    def observe(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Joint angles followed by the goal position."""
        return np.concatenate([q, goal], axis=-1).astype(np.float32)

    def _episode_start(self, seeded: bool, options: dict) -> tuple[np.ndarray, np.ndarray]:
        goal = self.goal_region.sample(self.np_random)
        q0 = self._sample_start_configuration(self.np_random)
        return self._override(q0, goal, options)
