"""Goal regions and the shelf of the TIAGo tasks (thesis §4.6, §5.3; Tables A.9, A.11).

Pure geometry (NumPy only, no PyBullet): the reaching task's goal ball, the shelf's boxes,
compartments and goal region. Every point is in the world frame, which is the robot's
``base_footprint`` frame (floor level under the base centre, x forward, z up), in m.
Numbers are this project's own choices, documented in ``docs/tiago.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.robots.tiago_model import TIAGO_DUAL_RIGHT, TIAGO_V0


@dataclass(frozen=True)
class Ball:
    """A solid ball: goals uniform in its volume.

    :param centre: centre in the world frame, m.
    :param radius: radius in m.
    """

    centre: tuple[float, float, float]
    radius: float

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """One point uniform in the ball (direction uniform on the sphere, radius ∝ U^(1/3))."""
        direction = rng.standard_normal(3)
        direction /= np.linalg.norm(direction)
        return np.asarray(self.centre) + self.radius * rng.uniform() ** (1 / 3) * direction

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        """Whether each point of ``points`` (shape ``(..., 3)``) lies in the ball."""
        return np.linalg.norm(np.asarray(points) - np.asarray(self.centre), axis=-1) <= self.radius + tolerance

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Corners ``(low, high)`` of the bounding box."""
        centre = np.asarray(self.centre, dtype=float)
        return centre - self.radius, centre + self.radius


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``low <= x <= high`` (m, world frame)."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    @property
    def volume(self) -> float:
        return float(np.prod(np.subtract(self.high, self.low)))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """One point uniform in the box."""
        return rng.uniform(self.low, self.high)

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        """Whether each point of ``points`` (shape ``(..., 3)``) lies in the box."""
        points = np.asarray(points)
        return np.all((points >= np.asarray(self.low) - tolerance) & (points <= np.asarray(self.high) + tolerance), -1)

    def crossed_by(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Whether each straight segment ``start → end`` (shapes ``(..., 3)``) meets the closed box.

        The slab method: the segment's parameter interval inside each axis' slab, intersected.
        """
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        low, high = np.asarray(self.low), np.asarray(self.high)
        direction = end - start
        parallel = direction == 0.0
        safe = np.where(parallel, 1.0, direction)
        t_low, t_high = (low - start) / safe, (high - start) / safe
        inside = (start >= low) & (start <= high)
        t_enter = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t_low, t_high))
        t_exit = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t_low, t_high))
        return np.maximum(t_enter.max(axis=-1), 0.0) <= np.minimum(t_exit.min(axis=-1), 1.0)


@dataclass(frozen=True)
class BoxUnion:
    """Disjoint boxes; goals uniform over their union (a box is picked ∝ its volume)."""

    boxes: tuple[Box, ...]

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """One point uniform over the union."""
        volumes = np.array([box.volume for box in self.boxes])
        return self.boxes[rng.choice(len(self.boxes), p=volumes / volumes.sum())].sample(rng)

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        """Whether each point of ``points`` (shape ``(..., 3)``) lies in one of the boxes."""
        return np.any([box.contains(points, tolerance) for box in self.boxes], axis=0)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Corners ``(low, high)`` of the bounding box of the union."""
        return (np.min([box.low for box in self.boxes], axis=0).astype(float),
                np.max([box.high for box in self.boxes], axis=0).astype(float))


#: A goal region: anything with ``sample(rng)``, ``contains(points)`` and ``bounds``.
GoalRegion = Ball | BoxUnion

#: TIAGo reaching goal region: the goal ball of robot v0 (:data:`~taskexp.robots.tiago_model.GOAL_BALL_V0`, own
#: choice; Table A.9 says "a spherical region in front of the robot"), centred 0.6 m ahead of the base centre,
#: 0.25 m to the arm's (right) side, 0.85 m above the floor, radius 0.2 m.
REACH_GOAL_REGION = Ball(*TIAGO_V0.goal_ball)


#: TIAGo reaching v1 (the TIAGo++ right arm): :data:`REACH_GOAL_REGION` moved with the shoulder
#: (:data:`~taskexp.robots.tiago_model.GOAL_BALL_V1`: (0.47, −0.45, 0.81), radius 0.2 m).
REACH_GOAL_REGION_V1 = Ball(*TIAGO_DUAL_RIGHT.goal_ball)


def reach_goal_region(version: int) -> Ball:
    """The goal region of TIAGo reaching version ``version`` (``taskexp/TiagoReach-v<version>``);
    every point of each is reachable collision-free by its robot (tested)."""
    return (REACH_GOAL_REGION, REACH_GOAL_REGION_V1)[check_version(version)]


@dataclass(frozen=True)
class StaticBox:
    """A named static box obstacle of a scene.

    :param name: name reported by collision queries (e.g. ``"shelf/board_1"``).
    :param centre: centre in the world frame, m.
    :param half_extents: half side lengths, m.
    :param rgba: colour in pictures.
    """

    name: str
    centre: np.ndarray
    half_extents: np.ndarray
    rgba: tuple[float, float, float, float] = (0.72, 0.55, 0.36, 1.0)


@dataclass(frozen=True)
class ShelfGeometry:
    """An open shelf facing the robot: side walls, a back wall and horizontal boards.

    The opening faces −x (the robot); all boxes are static and collide with the arm.
    Own choice of numbers (docs/tiago.md), sized so that both compartments are reachable.

    :param front_x: x of the front edges of boards and walls, m.
    :param depth: outer depth along x, m (back wall included).
    :param y_range: outer extent along y (right, left), m.
    :param board_tops: heights of the top faces of the boards, bottom first, m.
    :param board_thickness: board thickness, m.
    :param wall_thickness: thickness of the side and back walls, m.
    :param goal_margin: distance of the goal region from boards and walls, m.
    """

    front_x: float = 0.50
    depth: float = 0.30
    y_range: tuple[float, float] = (-0.55, 0.05)
    board_tops: tuple[float, ...] = (0.60, 0.90, 1.20)
    board_thickness: float = 0.02
    wall_thickness: float = 0.02
    goal_margin: float = 0.05

    @property
    def back_x(self) -> float:
        return self.front_x + self.depth

    @property
    def top(self) -> float:
        return self.board_tops[-1]

    def boxes(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """``(name, centre, half_extents)`` of every box of the shelf."""
        y0, y1 = self.y_range
        x0, x1 = self.front_x, self.back_x
        w, t = self.wall_thickness, self.board_thickness
        inner_x1 = x1 - w
        result = [
            ("side_wall_right", (x0 + x1) / 2, y0 + w / 2, self.top / 2, (x1 - x0) / 2, w / 2, self.top / 2),
            ("side_wall_left", (x0 + x1) / 2, y1 - w / 2, self.top / 2, (x1 - x0) / 2, w / 2, self.top / 2),
            ("back_wall", x1 - w / 2, (y0 + y1) / 2, self.top / 2, w / 2, (y1 - y0) / 2 - w, self.top / 2),
        ]
        for i, board_top in enumerate(self.board_tops):
            result.append((f"board_{i}", (x0 + inner_x1) / 2, (y0 + y1) / 2, board_top - t / 2,
                           (inner_x1 - x0) / 2, (y1 - y0) / 2 - w, t / 2))
        return [(name, np.array([cx, cy, cz]), np.array([hx, hy, hz])) for name, cx, cy, cz, hx, hy, hz in result]

    def obstacles(self) -> list[StaticBox]:
        """The shelf's boxes as named static obstacles (``shelf/<box name>``), wood-coloured."""
        return [StaticBox(f"shelf/{name}", centre, half) for name, centre, half in self.boxes()]

    def compartments(self) -> list[Box]:
        """The free space between consecutive boards, walls and the front plane."""
        y0, y1 = self.y_range
        w, t = self.wall_thickness, self.board_thickness
        return [Box((float(self.front_x), float(y0 + w), float(below)),
                    (float(self.back_x - w), float(y1 - w), float(above - t)))
                for below, above in zip(self.board_tops[:-1], self.board_tops[1:], strict=False)]

    def goal_region(self) -> BoxUnion:
        """Goals: the compartments shrunk by ``goal_margin`` on every side but the open front,
        where the region starts ``goal_margin`` inside the front plane as well."""
        g = self.goal_margin
        return BoxUnion(tuple(Box(tuple(float(v) for v in np.add(box.low, g)),  # type: ignore[arg-type]
                                  tuple(float(v) for v in np.subtract(box.high, g)))  # type: ignore[arg-type]
                              for box in self.compartments()))

    @property
    def centre(self) -> np.ndarray:
        """Centre of the goal region's bounding box (e.g. the TSB bias mean, thesis §5.3)."""
        low, high = self.goal_region().bounds
        return (low + high) / 2


#: The v0 shelf (``taskexp/TiagoShelf-v0``): two 0.28 m compartments; its well-informed bias centre lies
#: inside the middle board (docs/reproduction_shelf.md). Kept so that the runs stored on it keep their meaning.
SHELF_V0 = ShelfGeometry()

#: The v1 shelf (``taskexp/TiagoShelf-v1``), designed for the TIAGo++ right arm; every number's reason is
#: in docs/tiago.md § "The shelf (v1)".
SHELF_V1 = ShelfGeometry(front_x=0.35, depth=0.30, y_range=(-0.85, -0.05), board_tops=(0.50, 1.20),
                         board_thickness=0.02, wall_thickness=0.02, goal_margin=0.08)

#: Versions of the TIAGo scenes (the Gymnasium version of the task's id).
VERSIONS = (0, 1)


def check_version(version: int) -> int:
    """``version`` if it names a TIAGo task version (:data:`VERSIONS`), else a one-line :class:`TaskexpError`."""
    if version not in VERSIONS:
        raise TaskexpError(f"unknown TIAGo task version {version!r}; known: {', '.join(map(str, VERSIONS))}")
    return version


def shelf_geometry(version: int) -> ShelfGeometry:
    """The shelf of TIAGo shelf version ``version`` (``taskexp/TiagoShelf-v<version>``)."""
    return (SHELF_V0, SHELF_V1)[check_version(version)]
