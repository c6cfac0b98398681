"""The TIAGo simulator: one PyBullet world per task copy (thesis §4.6, §5.3; Tables A.9, A.11).

:class:`TiagoSim` holds a PyBullet client in DIRECT mode with the floor, the project's
TIAGo-like robot (``taskexp/data/tiago.urdf``, see :mod:`taskexp.robots.tiago_model`) and
static box obstacles, and offers what the task environments need: the velocity servo with
joint-limit clamping (:func:`drive`, lock-step over several worlds), collision queries,
rejection sampling of collision-free configurations, and pictures. It knows nothing of
goals, rewards or episodes.

Simulation choices (all documented, with their measured effect, in ``docs/tiago.md``):

* gravity 0 (thesis, Table A.9: PyBullet's gravity compensation was insufficient);
* physics step ``1 / PhysicsSettings.frequency`` s with a whole number of substeps per
  control step (the tasks use one: 25 Hz for reaching, 100 Hz for the shelf),
  :data:`SOLVER_ITERATIONS` solver iterations, contact ERP :data:`CONTACT_ERP`,
  deterministic overlapping pairs;
* ``VELOCITY_CONTROL`` motors with maximum force :data:`MOTOR_FORCE` on every arm joint; every
  physics step starts from the motor targets (``PhysicsSettings.preset_velocities``);
* self-collision on (``URDF_USE_SELF_COLLISION``; parent–child pairs excluded by PyBullet,
  plus the always-overlapping pairs of the model,
  :attr:`taskexp.robots.tiago_model.TiagoModel.self_collision_excluded_pairs`); the arm collides
  with the torso column, the upper torso, the mobile base, the floor and every obstacle;
* joint limits: before every physics substep the commanded velocity of each joint is
  clipped to ``[(lower − q)·f, (upper − q)·f]`` (``f`` the physics rate) so that no
  substep can carry a joint out of its range; a joint that still ends a substep outside
  (PyBullet's own limit constraint is soft) is put back onto the limit with zero velocity.
  Joint angles therefore never leave the range at any physics step;
* determinism: :meth:`TiagoSim.restore` restores a snapshot of the freshly built world
  (including the contact caches), so a start configuration and a command sequence fix the
  whole trajectory.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pybullet as pb

from taskexp.envs.tiago.geometry import StaticBox
from taskexp.errors import TaskexpError
from taskexp.robots.profile import OVERLAP_SAMPLES, ArmProfile
from taskexp.robots.tiago_model import ARM_JOINT_EFFORT, TIAGO_V0, TiagoModel
from taskexp.robots.urdf import UrdfRobot

#: Maximum force (N·m) of each arm joint's velocity motor: the URDF effort limit. Large
#: enough that a velocity jump of twice the action limit is reached within one physics step,
#: so commands are tracked to ≤ 1e-4 rad per control step in free space (docs/tiago.md).
MOTOR_FORCE = ARM_JOINT_EFFORT

#: Constraint-solver iterations per physics step (PyBullet's default is 50). Below ~50 the
#: seven coupled motors do not converge (tracking errors of several mrad); with 300 instead of
#: 100, full-speed impacts in reaching penetrate 0.2 instead of 2.6 mm (a sustained push into
#: the torso 12 instead of 8 mm), at no measurable cost (the solver stops early). docs/tiago.md.
SOLVER_ITERATIONS = 300

#: Contact error-reduction parameter: the fraction of a penetration removed per physics step.
#: At the 40 ms reaching step a sustained push into the torso column sank about twice as deep
#: with PyBullet's default (docs/tiago.md); the shelf's 10 ms step is insensitive to it.
CONTACT_ERP = 0.9

#: Minimum distance (m) between the robot and any other body or non-adjacent link for a
#: configuration to count as free in start sampling.
START_CLEARANCE = 0.01

#: Draws tried before giving up on a collision-free configuration.
MAX_START_DRAWS = 2000

#: Where visual-only markers wait while not shown (below the floor).
HIDDEN_POSITION = (0.0, 0.0, -5.0)

#: A camera: eye and target points (world frame, m) and vertical field of view (degrees).
Camera = tuple[tuple[float, float, float], tuple[float, float, float], float]


@dataclass(frozen=True)
class PhysicsSettings:
    """How PyBullet integrates a TIAGo world.

    :param frequency: physics rate in Hz; a whole multiple of the control rate.
    :param solver_iterations: constraint-solver iterations per physics step.
    :param contact_erp: contact error-reduction parameter in (0, 1], or ``None`` for PyBullet's
        default (the parameter is then not set; that is what the environments did before issue 9).
    :param motor_force: maximum force of every arm joint's velocity motor, N·m.
    :param preset_velocities: start every physics step from the motor targets (the joint
        velocities are set to them, then the motors hold them through the step): the state the
        stiff servo reaches within the step anyway, from which the solver converges faster
        (``stepSimulation`` about 25 % cheaper, same tracking and contacts; docs/tiago.md).
        ``False``: the velocities carry over from the previous step, as before issue 9.
    """

    frequency: float
    solver_iterations: int = SOLVER_ITERATIONS
    contact_erp: float | None = CONTACT_ERP
    motor_force: float = MOTOR_FORCE
    preset_velocities: bool = True

    def __post_init__(self):
        if not np.isfinite(self.frequency) or self.frequency <= 0:
            raise TaskexpError(f"physics frequency must be a positive number of Hz, got {self.frequency!r}")
        if isinstance(self.solver_iterations, bool) or not isinstance(self.solver_iterations, int) \
                or self.solver_iterations < 1:
            raise TaskexpError(f"solver iterations must be a positive integer, got {self.solver_iterations!r}")
        if self.contact_erp is not None and not 0 < self.contact_erp <= 1:
            raise TaskexpError(f"contact ERP must lie in (0, 1], got {self.contact_erp!r}")
        if not np.isfinite(self.motor_force) or self.motor_force <= 0:
            raise TaskexpError(f"motor force must be a positive number of N·m, got {self.motor_force!r}")
        if not isinstance(self.preset_velocities, bool):
            raise TaskexpError(f"preset velocities must be true or false, got {self.preset_velocities!r}")

    def substeps(self, control_frequency: float) -> int:
        """Physics steps per control step; an error unless the rates divide."""
        substeps = self.frequency / control_frequency
        if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
            raise TaskexpError(f"physics rate {self.frequency:g} Hz is no multiple of the control rate "
                               f"{control_frequency:g} Hz")
        return round(substeps)


class Contact(NamedTuple):
    """A contact (or near-contact) of the robot: its link, the other body and link, distance in m."""

    robot_link: str
    other_body: str
    other_link: str
    distance: float


class TiagoSim:
    """One PyBullet world: the floor, the robot and static obstacles.

    :param robot: kinematic model of the simulated URDF (joint names, limits, action limits).
    :param control_frequency: control rate in Hz (one :func:`drive` call is one control step).
    :param physics: integration settings.
    :param obstacles: static boxes that collide with the arm (e.g. the shelf).
    :param marker_radius: radius of the goal marker drawn by :meth:`render_image`, m.
    :param model: the robot profile (:class:`~taskexp.robots.profile.ArmProfile`) or the TIAGo model
        ``robot`` was built from (default robot v0, converted by :attr:`TiagoModel.profile`): its fixed links
        and always-overlapping link pairs are kept out of collision (pairs measured by
        :func:`always_overlapping_pairs` where the profile has none), its end-effector is :meth:`ee_position`'s.
    """

    def __init__(self, robot: UrdfRobot, control_frequency: float, physics: PhysicsSettings,
                 obstacles: Sequence[StaticBox] = (), marker_radius: float = 0.1,
                 model: TiagoModel | ArmProfile = TIAGO_V0):
        self.robot = robot
        self.model = model
        #: The profile of the simulated arm (fixed links, excluded pairs, end-effector).
        self.profile: ArmProfile = with_exclusions(model.profile if isinstance(model, TiagoModel) else model)
        self.physics = physics
        self.control_frequency = float(control_frequency)
        self.substeps = physics.substeps(control_frequency)
        self.lower = robot.joint_limits.lower.copy()
        self.upper = robot.joint_limits.upper.copy()
        self.action_limits = robot.action_limits.copy()
        self._client: int | None = pb.connect(pb.DIRECT)
        #: Joint angles as last set or driven (``None``: unknown, read from PyBullet). The arm
        #: state must change only through this class, so that this cache stays exact.
        self._q: list[float] | None = None
        self._bodies: dict[int, str] = {}
        self._markers: list[int] = []
        self._build(obstacles, marker_radius)

    # ---- world -----------------------------------------------------------------------

    @property
    def client_id(self) -> int | None:
        """The PyBullet physics client (``None`` once closed)."""
        return self._client

    def _call(self, function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        return function(*args, physicsClientId=self._client, **kwargs)

    def _build(self, obstacles: Sequence[StaticBox], marker_radius: float) -> None:
        call = self._call
        call(pb.setGravity, 0.0, 0.0, 0.0)
        contact = {} if self.physics.contact_erp is None else {"contactERP": self.physics.contact_erp}
        call(pb.setPhysicsEngineParameter, fixedTimeStep=1.0 / self.physics.frequency, numSubSteps=0,
             numSolverIterations=self.physics.solver_iterations, deterministicOverlappingPairs=1, **contact)
        self.floor_id = self._add_static_box(StaticBox("floor", np.array([0.0, 0.0, -0.01]), np.array([3.0, 3.0, 0.01]),
                                                       (0.82, 0.8, 0.76, 1.0)))
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_INERTIA_FROM_FILE
        self.robot_id = call(pb.loadURDF, str(self.robot.urdf), [0.0, 0.0, 0.0], useFixedBase=True, flags=flags)
        self._bodies[self.robot_id] = "robot"
        self.link_index = {self.robot.base_link: -1}
        joint_index = {}
        for j in range(call(pb.getNumJoints, self.robot_id)):
            info = call(pb.getJointInfo, self.robot_id, j)
            joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        self.link_name = {index: name for name, index in self.link_index.items()}
        self.arm_joints = [joint_index[name] for name in self.robot.joint_names]
        self.ee_link_index = self.link_index[self.profile.ee_link]
        fixed = [self.link_index[name] for name in self.profile.fixed_links]
        for a in fixed:
            for b in fixed:
                if a < b:
                    call(pb.setCollisionFilterPair, self.robot_id, self.robot_id, a, b, 0)
            call(pb.setCollisionFilterPair, self.robot_id, self.floor_id, a, -1, 0)
        for first, second in self.profile.self_collision_excluded_pairs or ():
            call(pb.setCollisionFilterPair, self.robot_id, self.robot_id, self.link_index[first],
                 self.link_index[second], 0)
        for obstacle in obstacles:
            body = self._add_static_box(obstacle)
            for link in fixed:  # static obstacles never move relative to the fixed torso/base
                call(pb.setCollisionFilterPair, self.robot_id, body, link, -1, 0)
        self._motor_forces = [self.physics.motor_force] * self.robot.n
        self.set_motors(np.zeros(self.robot.n))
        # The goal ball for pictures: visual only, parked below the floor until rendered.
        self._goal_marker = self.add_visual_sphere(HIDDEN_POSITION, marker_radius, (0.9, 0.1, 0.1, 0.55))
        self._markers.clear()
        self._world_state = call(pb.saveState)

    def _add_static_box(self, box: StaticBox) -> int:
        shape = self._call(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=list(box.half_extents))
        visual = self._call(pb.createVisualShape, pb.GEOM_BOX, halfExtents=list(box.half_extents),
                            rgbaColor=list(box.rgba))
        body = self._call(pb.createMultiBody, 0.0, shape, visual, list(box.centre))
        self._bodies[body] = box.name
        return body

    def body_names(self) -> dict[int, str]:
        """PyBullet body id → name (``robot``, ``floor``, obstacle names)."""
        return dict(self._bodies)

    def restore(self) -> None:
        """Back to the freshly built world: markers removed, snapshot (bodies, velocities,
        contact caches) restored, motors idle. The arm is where it was built (zero angles)."""
        for body in self._markers:
            self._call(pb.removeBody, body)
        self._markers.clear()  # the snapshot holds exactly the bodies of the built world
        self._call(pb.restoreState, self._world_state)
        self._q = None
        self.set_motors(np.zeros(self.robot.n))

    # ---- state -----------------------------------------------------------------------

    def set_motors(self, velocities: Sequence[float] | np.ndarray) -> None:
        """Velocity targets of the arm motors (rad/s), at the configured maximum force."""
        self._call(pb.setJointMotorControlArray, self.robot_id, self.arm_joints, pb.VELOCITY_CONTROL,
                   targetVelocities=list(velocities), forces=self._motor_forces)

    def joint_angles(self) -> np.ndarray:
        """Current arm joint angles in rad, shape ``(7,)``."""
        return np.array([s[0] for s in self._call(pb.getJointStates, self.robot_id, self.arm_joints)])

    def joint_velocities(self) -> np.ndarray:
        """Current arm joint velocities in rad/s, shape ``(7,)``."""
        return np.array([s[1] for s in self._call(pb.getJointStates, self.robot_id, self.arm_joints)])

    def set_joint_angles(self, q: Sequence[float] | np.ndarray) -> None:
        """Teleport the arm to ``q`` with zero velocity."""
        angles = [float(angle) for angle in np.asarray(q, dtype=float).reshape(self.robot.n)]
        for joint, angle in zip(self.arm_joints, angles, strict=True):
            self._call(pb.resetJointState, self.robot_id, joint, angle, 0.0)
        self._q = angles

    def ee_position(self) -> np.ndarray:
        """End-effector (the profile's ``ee_link`` origin; TIAGo: ``arm_tool_link``) position in the world
        frame from PyBullet, m."""
        state = self._call(pb.getLinkState, self.robot_id, self.ee_link_index, computeForwardKinematics=True)
        return np.array(state[4])

    # ---- collision queries -----------------------------------------------------------

    def robot_contacts(self, max_distance: float = 0.0) -> list[Contact]:
        """Contacts of the robot with other bodies or its own non-excluded links whose
        distance is at most ``max_distance`` (negative: penetration), after a fresh collision pass."""
        self._call(pb.performCollisionDetection)
        contacts = []
        for point in self._call(pb.getContactPoints, self.robot_id):
            if point[8] > max_distance:
                continue
            other = self._bodies.get(point[2], str(point[2]))
            other_link = self.link_name[point[4]] if point[2] == self.robot_id else str(point[4])
            contacts.append(Contact(self.link_name[point[3]], other, other_link, float(point[8])))
        return contacts

    def configuration_is_free(self, q: Sequence[float] | np.ndarray, clearance: float = START_CLEARANCE) -> bool:
        """Whether ``q`` keeps ``clearance`` from every obstacle and non-excluded link (the arm is left at ``q``)."""
        self.set_joint_angles(q)
        self._call(pb.performCollisionDetection)
        return all(point[8] >= clearance for point in self._call(pb.getContactPoints, self.robot_id))

    def sample_free_configuration(self, rng: np.random.Generator, fraction: float,
                                  clearance: float = START_CLEARANCE) -> np.ndarray:
        """Uniform over the central ``fraction`` of each joint range, rejecting configurations
        closer than ``clearance`` to a collision (uniform over the free part of that box)."""
        for _ in range(MAX_START_DRAWS):
            q = self.robot.sample_configurations(rng, 1, fraction)[0]
            if self.configuration_is_free(q, clearance):
                return q
        raise TaskexpError(f"no collision-free configuration in {MAX_START_DRAWS} draws")

    # ---- pictures --------------------------------------------------------------------

    def add_visual_sphere(self, position: Sequence[float], radius: float, rgba: Sequence[float]) -> int:
        """A visual-only sphere (no collision shape, no effect on the dynamics), e.g. for
        pictures. Markers are removed at the next :meth:`restore`."""
        visual = self._call(pb.createVisualShape, pb.GEOM_SPHERE, radius=float(radius), rgbaColor=list(rgba))
        body = self._call(pb.createMultiBody, 0.0, -1, visual, [float(v) for v in position])
        self._markers.append(body)
        return body

    def draw_trace(self, positions: np.ndarray, max_spheres: int = 200) -> None:
        """Small visual-only spheres along an end-effector path ``(k, 3)``, from green
        (start, larger) to blue; at most ``max_spheres``, evenly spaced along the path."""
        count = min(len(positions), max_spheres)
        chosen = np.unique(np.linspace(0, len(positions) - 1, count).round().astype(int))
        for rank, index in enumerate(chosen):
            blend = rank / max(len(chosen) - 1, 1)
            colour = (0.1, 0.75 * (1 - blend) + 0.2 * blend, 0.2 * (1 - blend) + 0.95 * blend, 1.0)
            self.add_visual_sphere(positions[index], 0.03 if rank == 0 else 0.012, colour)

    def render_image(self, width: int, height: int, camera: Camera,
                     goal: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """An RGB image ``(height, width, 3)`` from ``camera`` (TinyRenderer, no display needed),
        with the goal ball at ``goal`` (if given) as a translucent red sphere."""
        marker_position = [float(v) for v in goal] if goal is not None else list(HIDDEN_POSITION)
        self._call(pb.resetBasePositionAndOrientation, self._goal_marker, marker_position, [0, 0, 0, 1])
        eye, target, fov = camera
        view = pb.computeViewMatrix(list(eye), list(target), [0.0, 0.0, 1.0])
        projection = pb.computeProjectionMatrixFOV(fov, width / height, 0.05, 10.0)
        _, _, rgba, _, _ = self._call(pb.getCameraImage, width, height, view, projection,
                                      renderer=pb.ER_TINY_RENDERER, lightDirection=[1.0, -0.6, 2.0], shadow=0)
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[..., :3].copy()

    # ---- lifetime --------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self._client is not None:
            with contextlib.suppress(pb.error):  # already disconnected
                pb.disconnect(physicsClientId=self._client)
            self._client = None

    def __del__(self):  # pragma: no cover - best effort at interpreter shutdown
        with contextlib.suppress(Exception):
            self.close()

    # ---- the servo (used by drive) ---------------------------------------------------

    def _read_positions(self) -> list[float]:
        self._q = [s[0] for s in pb.getJointStates(self.robot_id, self.arm_joints, physicsClientId=self._client)]
        return self._q

    def _known_positions(self) -> list[float]:
        """The joint angles without a PyBullet call where they are known (see ``_q``)."""
        return self._read_positions() if self._q is None else self._q

    def _physics_step(self, targets: list[float]) -> None:
        if self.physics.preset_velocities:  # the angles are known: drive() read them
            pb.resetJointStatesMultiDof(self.robot_id, self.arm_joints,
                                        targetValues=[[angle] for angle in self._known_positions()],
                                        targetVelocities=[[v] for v in targets], physicsClientId=self._client)
        pb.setJointMotorControlArray(self.robot_id, self.arm_joints, pb.VELOCITY_CONTROL, targetVelocities=targets,
                                     forces=self._motor_forces, physicsClientId=self._client)
        pb.stepSimulation(physicsClientId=self._client)

    def _put_on_limit(self, joint: int, angle: float) -> None:
        pb.resetJointState(self.robot_id, self.arm_joints[joint], angle, 0.0, physicsClientId=self._client)
        if self._q is not None:
            self._q[joint] = angle


def drive(sims: Sequence[TiagoSim], commands: np.ndarray) -> np.ndarray:
    """Track joint-velocity commands for one control step in every world, in lock-step.

    ``commands[i]`` (rad/s, shape ``(len(sims), 7)``) is clipped to the action limits and
    tracked by ``sims[i]``'s velocity motors over its substeps. Before each substep the motor
    targets are clipped so that the substep cannot carry a joint past a limit; a joint that
    overran its limit anyway is put back onto it with zero velocity. The clipping runs on
    all worlds at once; the worlds are independent, so world ``i`` evolves exactly as it
    would alone. All worlds must share robot, physics settings and control rate (the caller's
    duty, checked once by :class:`~taskexp.envs.tiago.vec.TiagoVecEnv`, not on this hot path).

    :return: joint angles after the control step, shape ``(len(sims), 7)``.
    """
    first = sims[0]
    rate, lower, upper = first.physics.frequency, first.lower, first.upper
    commands = np.clip(np.asarray(commands, dtype=float).reshape(len(sims), first.robot.n),
                       -first.action_limits, first.action_limits)
    q = _onto_limits(sims, np.array([sim._known_positions() for sim in sims]), lower, upper)
    for _ in range(first.substeps):
        targets = np.minimum(np.maximum(commands, (lower - q) * rate), (upper - q) * rate)
        for sim, target in zip(sims, targets.tolist(), strict=True):
            sim._physics_step(target)
        q = _onto_limits(sims, np.array([sim._read_positions() for sim in sims]), lower, upper)
    return q


def _onto_limits(sims: Sequence[TiagoSim], q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Put joints that lie outside their range back onto the limit (zero velocity); return the angles."""
    outside = (q < lower) | (q > upper)
    if outside.any():
        for i, j in zip(*np.nonzero(outside), strict=True):
            q[i, j] = lower[j] if q[i, j] < lower[j] else upper[j]
            sims[i]._put_on_limit(int(j), float(q[i, j]))
    return q


_MEASURED_PAIRS: dict[tuple[str, str, str], tuple[tuple[str, str], ...]] = {}


def with_exclusions(profile: ArmProfile) -> ArmProfile:
    """``profile`` with its self-collision exclusions: its own, or :func:`always_overlapping_pairs`
    (measured once per URDF content and end-effector in a process)."""
    if profile.self_collision_excluded_pairs is not None:
        return profile
    key = (str(profile.urdf_path), profile.sha256, profile.ee_link)
    if key not in _MEASURED_PAIRS:
        _MEASURED_PAIRS[key] = always_overlapping_pairs(profile)
    return profile.with_exclusions(_MEASURED_PAIRS[key])


def always_overlapping_pairs(profile: ArmProfile, samples: int = OVERLAP_SAMPLES,
                             seed: int = 0) -> tuple[tuple[str, str], ...]:
    """The non-adjacent link pairs of ``profile``'s URDF whose collision shapes touch or overlap
    (PyBullet contact distance ≤ 0) in every one of ``samples`` configurations uniform over the
    chain's full joint ranges (``default_rng(seed)``; the rule by which tiago_model's exclusions were
    chosen). Pairs of fixed links are not considered (they never collide); movable joints off the
    chain stay at 0."""
    robot = profile.robot()
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(profile.urdf_path), [0.0, 0.0, 0.0], useFixedBase=True,
                           flags=pb.URDF_USE_SELF_COLLISION, physicsClientId=client)
        names = {-1: robot.base_link}
        joints = {}
        for j in range(pb.getNumJoints(body, physicsClientId=client)):
            info = pb.getJointInfo(body, j, physicsClientId=client)
            joints[info[1].decode()] = j
            names[j] = info[12].decode()
        index = {name: i for i, name in names.items()}
        fixed = {index[name] for name in profile.fixed_links if name in index}
        arm = [joints[name] for name in robot.joint_names]
        counts: dict[tuple[int, int], int] = {}
        for q in robot.sample_configurations(np.random.default_rng(seed), samples, 1.0):
            for joint, angle in zip(arm, q, strict=True):
                pb.resetJointState(body, joint, float(angle), 0.0, physicsClientId=client)
            pb.performCollisionDetection(physicsClientId=client)
            touching = {tuple(sorted((point[3], point[4])))
                        for point in pb.getContactPoints(body, body, physicsClientId=client) if point[8] <= 0.0}
            for pair in touching:
                counts[pair] = counts.get(pair, 0) + 1
    finally:
        pb.disconnect(physicsClientId=client)
    pairs = [(names[a], names[b]) for (a, b), count in sorted(counts.items())
             if count == samples and a != b and not (a in fixed and b in fixed)]
    return tuple(pairs)
