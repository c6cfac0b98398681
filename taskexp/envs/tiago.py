"""TIAGo reaching and TIAGo shelf environments in PyBullet (thesis §4.6, §5.3; Tables A.9, A.11).

Both environments simulate the project's TIAGo-like robot (``taskexp/data/tiago.urdf``,
see :mod:`taskexp.robots.tiago_model`) with one PyBullet client in DIRECT mode per
instance. They share :class:`TiagoEnv`; the subclasses only choose the control rate, the
goal region, the obstacles, the observation and when the start is drawn.

Simulation choices (all documented in ``docs/tiago.md``):

* gravity 0 (thesis, Table A.9: PyBullet's gravity compensation was insufficient);
* physics step ``1 / PHYSICS_FREQUENCY`` s with a fixed number of substeps per control step
  (8 at 25 Hz, 2 at 100 Hz), 100 solver iterations, deterministic overlapping pairs;
* ``VELOCITY_CONTROL`` motors with maximum force :data:`MOTOR_FORCE` on every arm joint;
* self-collision on (``URDF_USE_SELF_COLLISION``; parent–child pairs excluded by PyBullet,
  plus the two always-overlapping pairs of
  :data:`taskexp.robots.tiago_model.SELF_COLLISION_EXCLUDED_PAIRS`), the arm collides
  with the torso column, the upper torso, the mobile base, the floor and the shelf;
* joint limits: before every physics substep the commanded velocity of each joint is
  clipped to ``[(lower − q)·f, (upper − q)·f]`` (``f`` the physics rate) so that no
  substep can carry a joint out of its range; a joint that still ends a substep outside
  (PyBullet's own limit constraint is soft) is put back onto the limit with zero velocity.
  Joint angles therefore never leave the range at any physics step.
* determinism: every reset restores a snapshot of the freshly built world (including the
  contact caches) before setting the start, so a seed fixes the whole trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import gymnasium as gym
import numpy as np
import pybullet as pb
from gymnasium import spaces

from taskexp.robots.tiago_model import (
    ARM_JOINT_EFFORT,
    FIXED_LINKS,
    SELF_COLLISION_EXCLUDED_PAIRS,
)
from taskexp.robots.urdf import TIAGO_EE_LINK, UrdfRobot, tiago


#: Physics rate in Hz: 8 substeps per 25 Hz control step, 2 per 100 Hz control step. The
#: fastest arm points move < 5 mm per physics step, well below board thickness (2 cm) and
#: link radii (≥ 3.5 cm), so contacts are never tunnelled.
PHYSICS_FREQUENCY = 200

#: Maximum force (N·m) of each arm joint's velocity motor: the URDF effort limit. Large
#: enough that a velocity jump of twice the action limit is reached within one 5 ms substep,
#: so commands are tracked to ≈2e-5 rad per control step in free space (60 N·m: 2–5 mrad).
MOTOR_FORCE = ARM_JOINT_EFFORT

#: Constraint-solver iterations per physics step (PyBullet's default is 50). The seven
#: coupled velocity motors and contacts need many to converge: with 10–30 iterations tracking
#: errors reached 1–5 mrad per control step and a 500 N·m push penetrated the torso 1.7 cm;
#: with 100 both vanish (≈2e-5 rad, ≈2 mm), at hardly any extra cost (the solver stops early).
SOLVER_ITERATIONS = 100

#: Minimum distance (m) between the robot and any other body or non-adjacent link for a
#: start configuration to be accepted.
START_CLEARANCE = 0.01

#: Goal radius in m (thesis, Tables A.9 and A.11).
GOAL_RADIUS = 0.1

#: Fraction of each joint range the start configuration is drawn from (Tables A.9, A.11).
START_RANGE_FRACTION = 0.8

#: Where visual-only markers wait while not shown (below the floor).
HIDDEN_POSITION = (0.0, 0.0, -5.0)

#: Draws tried before giving up on a collision-free start configuration.
MAX_START_DRAWS = 2000


# --------------------------------------------------------------------------------------
# Goal regions and the shelf
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Ball:
    """A solid ball: goals uniform in its volume.

    :param centre: centre in the world (``base_footprint``) frame, m.
    :param radius: radius in m.
    """

    centre: tuple[float, float, float]
    radius: float

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        direction = rng.standard_normal(3)
        direction /= np.linalg.norm(direction)
        return np.asarray(self.centre) + self.radius * rng.uniform() ** (1 / 3) * direction

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        return np.linalg.norm(np.asarray(points) - np.asarray(self.centre), axis=-1) <= self.radius + tolerance

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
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
        return rng.uniform(self.low, self.high)

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        points = np.asarray(points)
        return np.all((points >= np.asarray(self.low) - tolerance) & (points <= np.asarray(self.high) + tolerance), -1)


@dataclass(frozen=True)
class BoxUnion:
    """Disjoint boxes; goals uniform over their union (a box is picked ∝ its volume)."""

    boxes: tuple[Box, ...]

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        volumes = np.array([box.volume for box in self.boxes])
        return self.boxes[rng.choice(len(self.boxes), p=volumes / volumes.sum())].sample(rng)

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        return np.any([box.contains(points, tolerance) for box in self.boxes], axis=0)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.min([box.low for box in self.boxes], axis=0).astype(float),
                np.max([box.high for box in self.boxes], axis=0).astype(float))


#: TIAGo reaching goal region (own choice, Table A.9 says "a spherical region in front of
#: the robot"): centred 0.6 m ahead of the base centre, 0.25 m to the arm's (right) side,
#: 0.85 m above the floor, radius 0.2 m. Every point is reachable collision-free (tested).
REACH_GOAL_REGION = Ball((0.6, -0.25, 0.85), 0.2)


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

    def compartments(self) -> list[Box]:
        """The free space between consecutive boards, walls and the front plane."""
        y0, y1 = self.y_range
        w, t = self.wall_thickness, self.board_thickness
        return [Box((float(self.front_x), float(y0 + w), float(below)), (float(self.back_x - w), float(y1 - w), float(above - t)))
                for below, above in zip(self.board_tops[:-1], self.board_tops[1:])]

    def goal_region(self) -> BoxUnion:
        """Goals: the compartments shrunk by ``goal_margin`` on every side but the open front,
        where the region starts ``goal_margin`` inside the front plane as well."""
        g = self.goal_margin
        return BoxUnion(tuple(Box(tuple(float(v) for v in np.add(box.low, g)), tuple(float(v) for v in np.subtract(box.high, g)))
                              for box in self.compartments()))

    @property
    def centre(self) -> np.ndarray:
        """Centre of the goal region's bounding box (e.g. the TSB bias mean, thesis §5.3)."""
        low, high = self.goal_region().bounds
        return (low + high) / 2


# --------------------------------------------------------------------------------------
# The environments
# --------------------------------------------------------------------------------------


class Contact(NamedTuple):
    """A contact (or near-contact) of the robot: its link, the other body and link, distance in m."""

    robot_link: str
    other_body: str
    other_link: str
    distance: float


class TiagoEnv(gym.Env):
    """Shared core of the TIAGo environments: a velocity-controlled 7-DoF arm in PyBullet.

    Subclasses define the goal region, obstacles, observation and when starts are drawn.

    :param control_frequency: control rate in Hz (Δt = 1 / control_frequency).
    :param goal_radius: radius of the rewarded ball around the goal, m.
    :param physics_frequency: physics rate in Hz; must be a multiple of the control rate.
    :param motor_force: maximum force of every arm joint's velocity motor, N·m.
    :param render_mode: ``None`` or ``"rgb_array"``.
    :param render_size: ``(width, height)`` of rendered images in pixels.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    #: Camera of :meth:`render`: eye and target points (world frame, m), vertical field of view (degrees).
    camera = ((-0.9, -1.7, 1.7), (0.3, -0.25, 0.75), 45.0)

    def __init__(self, control_frequency: float, goal_radius: float = GOAL_RADIUS,
                 physics_frequency: float = PHYSICS_FREQUENCY, motor_force: float = MOTOR_FORCE,
                 render_mode: str | None = None, render_size: tuple[int, int] = (640, 480)):
        substeps = physics_frequency / control_frequency
        if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
            raise ValueError(f"physics rate {physics_frequency} Hz is no multiple of the control rate {control_frequency} Hz")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.control_frequency = float(control_frequency)
        self.physics_frequency = float(physics_frequency)
        self.substeps = int(round(substeps))
        self.goal_radius = float(goal_radius)
        self.motor_force = float(motor_force)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.metadata = {**self.metadata, "render_fps": int(round(control_frequency))}
        #: Kinematic model of the same URDF (for Jacobian methods, TAAS, TSB).
        self.robot: UrdfRobot = tiago(control_dt=1.0 / control_frequency)
        self._lower = self.robot.joint_limits.lower.copy()
        self._upper = self.robot.joint_limits.upper.copy()
        self._lower_list, self._upper_list = self._lower.tolist(), self._upper.tolist()
        self._action_limits = self.robot.action_limits.copy()
        self.action_space = spaces.Box(-self._action_limits.astype(np.float32), self._action_limits.astype(np.float32),
                                       dtype=np.float32)
        self.observation_space = self._observation_space()
        self.goal = np.zeros(3)
        self._client: int | None = None
        self._build_world()

    # ---- world -----------------------------------------------------------------------

    @property
    def client_id(self) -> int | None:
        """The PyBullet physics client of this environment (``None`` once closed)."""
        return self._client

    def _call(self, function, *args, **kwargs):
        return function(*args, physicsClientId=self._client, **kwargs)

    def _build_world(self) -> None:
        self._client = pb.connect(pb.DIRECT)
        call = self._call
        call(pb.setGravity, 0.0, 0.0, 0.0)
        call(pb.setPhysicsEngineParameter, fixedTimeStep=1.0 / self.physics_frequency, numSubSteps=0,
             numSolverIterations=SOLVER_ITERATIONS, deterministicOverlappingPairs=1)
        self._bodies: dict[int, str] = {}
        floor_shape = call(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=[3.0, 3.0, 0.01])
        floor_visual = call(pb.createVisualShape, pb.GEOM_BOX, halfExtents=[3.0, 3.0, 0.01], rgbaColor=[0.82, 0.8, 0.76, 1])
        self.floor_id = call(pb.createMultiBody, 0.0, floor_shape, floor_visual, [0.0, 0.0, -0.01])
        self._bodies[self.floor_id] = "floor"
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_INERTIA_FROM_FILE
        self.robot_id = call(pb.loadURDF, str(self.robot.urdf), [0.0, 0.0, 0.0], useFixedBase=True, flags=flags)
        self._bodies[self.robot_id] = "robot"
        self._link_index = {"base_footprint": -1}
        for j in range(call(pb.getNumJoints, self.robot_id)):
            info = call(pb.getJointInfo, self.robot_id, j)
            self._link_index[info[12].decode()] = j
        self._link_name = {index: name for name, index in self._link_index.items()}
        joint_index = {call(pb.getJointInfo, self.robot_id, j)[1].decode(): j for j in range(len(self._link_index) - 1)}
        self.arm_joints = [joint_index[name] for name in self.robot.joint_names]
        self.ee_link_index = self._link_index[TIAGO_EE_LINK]
        fixed = [self._link_index[name] for name in FIXED_LINKS]
        for a in fixed:
            for b in fixed:
                if a < b:
                    call(pb.setCollisionFilterPair, self.robot_id, self.robot_id, a, b, 0)
            call(pb.setCollisionFilterPair, self.robot_id, self.floor_id, a, -1, 0)
        for a, b in SELF_COLLISION_EXCLUDED_PAIRS:
            call(pb.setCollisionFilterPair, self.robot_id, self.robot_id, self._link_index[a], self._link_index[b], 0)
        for body in self._build_obstacles():
            for link in fixed:  # static obstacles never move relative to the fixed torso/base
                call(pb.setCollisionFilterPair, self.robot_id, body, link, -1, 0)
        self._motor_forces = [self.motor_force] * self.robot.n
        self._set_motors(np.zeros(self.robot.n))
        self._markers: list[int] = []
        # The goal ball for pictures: visual only, parked below the floor until rendered.
        self._goal_marker = self.add_visual_sphere(HIDDEN_POSITION, self.goal_radius, (0.9, 0.1, 0.1, 0.55))
        self._markers.clear()
        self._world_state = call(pb.saveState)

    def _build_obstacles(self) -> list[int]:
        """Create static obstacles; return their body ids (none by default)."""
        return []

    def _add_static_box(self, name: str, centre: np.ndarray, half_extents: np.ndarray, rgba: Sequence[float]) -> int:
        shape = self._call(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=list(half_extents))
        visual = self._call(pb.createVisualShape, pb.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba))
        body = self._call(pb.createMultiBody, 0.0, shape, visual, list(centre))
        self._bodies[body] = name
        return body

    def add_visual_sphere(self, position: Sequence[float], radius: float, rgba: Sequence[float]) -> int:
        """A visual-only sphere (no collision shape, no effect on the dynamics), e.g. for
        pictures. Markers are removed at the next :meth:`reset`."""
        visual = self._call(pb.createVisualShape, pb.GEOM_SPHERE, radius=float(radius), rgbaColor=list(rgba))
        body = self._call(pb.createMultiBody, 0.0, -1, visual, list(map(float, position)))
        self._markers.append(body)
        return body

    def _remove_markers(self) -> None:
        for body in self._markers:
            self._call(pb.removeBody, body)
        self._markers.clear()

    # ---- state -----------------------------------------------------------------------

    def _set_motors(self, velocities: np.ndarray) -> None:
        self._call(pb.setJointMotorControlArray, self.robot_id, self.arm_joints, pb.VELOCITY_CONTROL,
                   targetVelocities=list(velocities), forces=self._motor_forces)

    def joint_positions(self) -> np.ndarray:
        """Current arm joint angles in rad, shape ``(7,)``."""
        return np.array([s[0] for s in self._call(pb.getJointStates, self.robot_id, self.arm_joints)])

    def joint_velocities(self) -> np.ndarray:
        """Current arm joint velocities in rad/s, shape ``(7,)``."""
        return np.array([s[1] for s in self._call(pb.getJointStates, self.robot_id, self.arm_joints)])

    def set_joint_positions(self, q: Sequence[float]) -> None:
        """Teleport the arm to ``q`` (zero velocity); the goal and episode are unchanged."""
        for joint, angle in zip(self.arm_joints, np.asarray(q, dtype=float)):
            self._call(pb.resetJointState, self.robot_id, joint, float(angle), 0.0)

    def ee_position(self) -> np.ndarray:
        """End-effector (``arm_tool_link`` origin) position in the world frame, m."""
        state = self._call(pb.getLinkState, self.robot_id, self.ee_link_index, computeForwardKinematics=True)
        return np.array(state[4])

    def robot_contacts(self, max_distance: float = 0.0) -> list[Contact]:
        """Contacts of the robot with other bodies or its own non-excluded links whose
        distance is at most ``max_distance`` (negative: penetration), after a fresh collision pass."""
        self._call(pb.performCollisionDetection)
        contacts = []
        for point in self._call(pb.getContactPoints, self.robot_id):
            if point[8] > max_distance:
                continue
            other = self._bodies.get(point[2], str(point[2]))
            other_link = self._link_name[point[4]] if point[2] == self.robot_id else str(point[4])
            contacts.append(Contact(self._link_name[point[3]], other, other_link, float(point[8])))
        return contacts

    def configuration_is_free(self, q: Sequence[float], clearance: float = START_CLEARANCE) -> bool:
        """Whether ``q`` keeps ``clearance`` from every obstacle and non-excluded link (the arm is left at ``q``)."""
        self.set_joint_positions(q)
        self._call(pb.performCollisionDetection)
        return all(point[8] >= clearance for point in self._call(pb.getContactPoints, self.robot_id))

    def _sample_start_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform over the central 80 % of each joint range, rejecting configurations closer
        than :data:`START_CLEARANCE` to a collision (uniform over the free part of that box)."""
        for _ in range(MAX_START_DRAWS):
            q = self.robot.sample_configurations(rng, 1, START_RANGE_FRACTION)[0]
            if self.configuration_is_free(q):
                return q
        raise RuntimeError(f"no collision-free start configuration in {MAX_START_DRAWS} draws")

    # ---- gymnasium API ---------------------------------------------------------------

    def _observation_space(self) -> spaces.Box:
        raise NotImplementedError

    def _observation(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _episode_start(self, seeded: bool, options: dict) -> tuple[np.ndarray, np.ndarray]:
        """``(start configuration, goal)`` of the episode being reset."""
        raise NotImplementedError

    def _override(self, q0: np.ndarray, goal: np.ndarray, options: dict) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``options["q0"]`` (clipped to the joint limits) and ``options["goal"]``."""
        if options.get("q0") is not None:
            q0 = self.robot.joint_limits.clip(_validated("q0", options["q0"], (self.robot.n,)))
        if options.get("goal") is not None:
            goal = _validated("goal", options["goal"], (3,))
        return q0, goal

    def _info(self, q: np.ndarray, ee_position: np.ndarray) -> dict[str, Any]:
        """The keys of the planar environment: ``ee_position``, ``goal``, ``q``, ``distance``, ``in_goal``."""
        distance = float(np.linalg.norm(ee_position - self.goal))
        return {"ee_position": ee_position, "goal": self.goal.copy(), "q": np.array(q, dtype=float),
                "distance": distance, "in_goal": distance <= self.goal_radius}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        self._remove_markers()  # the snapshot holds exactly the bodies of the built world
        self._call(pb.restoreState, self._world_state)
        q0, goal = self._episode_start(seed is not None, options)
        self.goal = np.asarray(goal, dtype=float).copy()
        self.set_joint_positions(q0)
        self._set_motors(np.zeros(self.robot.n))
        q0 = np.asarray(q0, dtype=float)
        return self._observation(q0), self._info(q0, self.ee_position())

    def step(self, action):
        command = np.clip(np.asarray(action, dtype=float).reshape(self.robot.n), -self._action_limits, self._action_limits)
        q = self._drive(command)
        info = self._info(q, self.ee_position())
        reward = 1.0 if info["in_goal"] else 0.0
        return self._observation(q), reward, False, False, info

    def _drive(self, command: np.ndarray) -> np.ndarray:
        """Track the joint velocities ``command`` for one control step; return the joint angles.

        Before each substep the motor targets are clipped so that the substep cannot carry
        a joint past a limit; a joint that overran its limit anyway is put back onto it with
        zero velocity (:meth:`_enforce_joint_limits`). Plain-float arithmetic on 7 values is
        used here because this loop is the environments' hot path.
        """
        rate = self.physics_frequency
        call, robot, joints = self._call, self.robot_id, self.arm_joints
        bounds = list(zip(command.tolist(), self._lower.tolist(), self._upper.tolist()))
        q = self._enforce_joint_limits([s[0] for s in call(pb.getJointStates, robot, joints)])
        for _ in range(self.substeps):
            targets = [min(max(u, (lo - qi) * rate), (hi - qi) * rate) for (u, lo, hi), qi in zip(bounds, q)]
            call(pb.setJointMotorControlArray, robot, joints, pb.VELOCITY_CONTROL,
                 targetVelocities=targets, forces=self._motor_forces)
            call(pb.stepSimulation)
            q = self._enforce_joint_limits([s[0] for s in call(pb.getJointStates, robot, joints)])
        return np.array(q)

    def _enforce_joint_limits(self, q: list[float]) -> list[float]:
        """Put joints that lie outside their range back onto the limit (zero velocity)."""
        for i, (angle, lo, hi) in enumerate(zip(q, self._lower_list, self._upper_list)):
            if angle < lo or angle > hi:
                q[i] = lo if angle < lo else hi
                self._call(pb.resetJointState, self.robot_id, self.arm_joints[i], q[i], 0.0)
        return q

    # ---- pictures --------------------------------------------------------------------

    def render_image(self, width: int | None = None, height: int | None = None, show_goal: bool = True) -> np.ndarray:
        """An RGB image ``(height, width, 3)`` of the scene from :attr:`camera` (TinyRenderer,
        no display needed), with the goal ball as a translucent red sphere."""
        width, height = width or self.render_size[0], height or self.render_size[1]
        marker_position = list(self.goal) if show_goal else list(HIDDEN_POSITION)
        self._call(pb.resetBasePositionAndOrientation, self._goal_marker, marker_position, [0, 0, 0, 1])
        eye, target, fov = self.camera
        view = pb.computeViewMatrix(list(eye), list(target), [0.0, 0.0, 1.0])
        projection = pb.computeProjectionMatrixFOV(fov, width / height, 0.05, 10.0)
        _, _, rgba, _, _ = self._call(pb.getCameraImage, width, height, view, projection,
                                      renderer=pb.ER_TINY_RENDERER, lightDirection=[1.0, -0.6, 2.0], shadow=0)
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[..., :3].copy()

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_image()
        return None

    def close(self) -> None:
        if self._client is not None:
            try:
                pb.disconnect(physicsClientId=self._client)
            except pb.error:  # pragma: no cover - already disconnected
                pass
            self._client = None
        super().close()

    def __del__(self):  # pragma: no cover - best effort at interpreter shutdown
        try:
            self.close()
        except Exception:
            pass


def _validated(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ValueError(f"options[{name!r}] must be {shape[0]} finite numbers, got {value!r}")
    return array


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
    ball :data:`REACH_GOAL_REGION` (centre (0.6, −0.25, 0.85) m, radius 0.2 m, world =
    ``base_footprint`` frame) and the start configuration uniform over the central 80 % of
    each joint range (collision-free draws only). Later ``reset()`` calls without a seed
    restart the same trial (thesis §4.6: goal and start are sampled once at the beginning
    of training); a new seed or ``options={"new_trial": True}`` starts a new trial.
    ``options={"goal": xyz, "q0": q}`` replaces the trial's goal and/or start (an override
    becomes part of the trial, as in the planar environment).

    ## Episode End

    No termination; truncation after 500 steps through the ``max_episode_steps`` of the
    registration (``gymnasium.make("taskexp/TiagoReach-v0")``).

    ## Arguments

    ``goal_radius`` (0.1), ``goal_region`` (a :class:`Ball`), ``physics_frequency`` (200 Hz),
    ``motor_force`` (500 N·m), ``render_mode`` (``None`` or ``"rgb_array"``), ``render_size``.
    ``info`` (reset and step) holds ``ee_position`` (3,), ``goal`` (3,), ``q`` (7,), the
    end-effector's ``distance`` to the goal and ``in_goal``, as in the planar environment.
    ``env.unwrapped.robot`` is the :class:`~taskexp.robots.urdf.UrdfRobot` of the same URDF.
    """

    def __init__(self, goal_region: Ball = REACH_GOAL_REGION, **kwargs):
        self.goal_region = goal_region
        self._trial: tuple[np.ndarray, np.ndarray] | None = None
        super().__init__(control_frequency=25.0, **kwargs)

    def _observation_space(self) -> spaces.Box:
        return spaces.Box(self._lower.astype(np.float32), self._upper.astype(np.float32), dtype=np.float32)

    def _observation(self, q: np.ndarray) -> np.ndarray:
        return q.astype(np.float32)

    def _episode_start(self, seeded: bool, options: dict) -> tuple[np.ndarray, np.ndarray]:
        if seeded or self._trial is None or options.get("new_trial", False):
            goal = self.goal_region.sample(self.np_random)
            self._trial = (self._sample_start_configuration(self.np_random), goal)
        q0, goal = self._override(*self._trial, options)
        self._trial = (q0, goal)
        return q0.copy(), goal.copy()


class TiagoShelfEnv(TiagoEnv):
    """TIAGo in front of a shelf (thesis Fig. 5.1, §5.3, Table A.11).

    ## Description

    The same robot as :class:`TiagoReachEnv` stands in front of an open shelf
    (:class:`ShelfGeometry`: two side walls, a back wall and three boards, static boxes
    that collide with the arm). The end-effector shall reach a ball of radius 0.1 m around
    a goal inside the shelf; the goal changes every episode and is observed.

    ## Action Space

    ``Box(-a, a, (7,), float32)``: joint velocity commands in rad/s at 100 Hz, with the
    limits of Table A.11 (those of :class:`TiagoReachEnv`).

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
    (200 Hz), ``motor_force`` (500 N·m), ``render_mode``, ``render_size``. ``info`` holds
    ``ee_position``, ``goal``, ``q``, ``distance`` and ``in_goal`` (see :class:`TiagoReachEnv`).
    """

    camera = ((-0.9, -1.7, 1.8), (0.4, -0.25, 0.75), 45.0)

    def __init__(self, shelf: ShelfGeometry = ShelfGeometry(), **kwargs):
        self.shelf = shelf
        self.goal_region = shelf.goal_region()
        super().__init__(control_frequency=100.0, **kwargs)

    def _build_obstacles(self) -> list[int]:
        wood = (0.72, 0.55, 0.36, 1.0)
        self.shelf_ids = [self._add_static_box(f"shelf/{name}", centre, half, wood)
                          for name, centre, half in self.shelf.boxes()]
        return self.shelf_ids

    def _observation_space(self) -> spaces.Box:
        low, high = self.goal_region.bounds
        return spaces.Box(np.concatenate([self._lower, low]).astype(np.float32),
                          np.concatenate([self._upper, high]).astype(np.float32), dtype=np.float32)

    def _observation(self, q: np.ndarray) -> np.ndarray:
        return np.concatenate([q, self.goal]).astype(np.float32)

    def _episode_start(self, seeded: bool, options: dict) -> tuple[np.ndarray, np.ndarray]:
        goal = self.goal_region.sample(self.np_random)
        q0 = self._sample_start_configuration(self.np_random)
        return self._override(q0, goal, options)
