"""A MuJoCo physics backend for the TIAGo tasks (issue 17): :class:`MujocoTiagoSim` and :func:`drive`.

A drop-in counterpart of :class:`taskexp.envs.tiago.sim.TiagoSim` for what the task layer calls on
``self.sim`` (``restore``, ``set_joint_angles``, ``joint_angles``/``joint_velocities``, ``drive``
with joint-limit clamping over several worlds, ``ee_position``, ``robot_contacts``,
``configuration_is_free``, ``sample_free_configuration``, ``render_image``/``draw_trace``), built
from the same URDF (``robot.urdf``, i.e. ``taskexp/data/tiago.urdf``) and the same
:class:`StaticBox` obstacles through ``mujoco.MjSpec``. The constructor mirrors TiagoSim's.

Wiring (issue 17): ``TiagoEnv(physics="mujoco")`` builds this simulator and drives with this
module's :func:`drive` (``TiagoEnv.drive``, also used by ``TiagoVecEnv``); runs select it with
``RunConfig.physics`` / ``--physics mujoco`` (docs/tiago.md, "MuJoCo backend"). Not carried over:

* The PyBullet-only settings (``solver_iterations``, ``contact_erp``) have no meaning here;
  ``physics_frequency`` of a PyBullet :class:`PhysicsSettings` is not taken over (4 substeps, below).
* ``TiagoSim.client_id`` (used by two PyBullet-specific tests) has no counterpart.
* Start sampling uses true distances (below), so starts can differ from PyBullet's for the same seed.

Model (``build_spec``; every figure measured on this machine with mujoco 4.2.0, PyBullet 3.2.7):

* URDF import with ``fusestatic="false"`` (a ``<mujoco><compiler>`` element injected into the URDF
  text before ``MjSpec.from_string``; a plain ``from_file`` merges every fixed-joint link into the
  world or its parent, losing the names ``torso_fixed_link``, ``torso_lift_link``, ``arm_tool_link``
  and making per-link exclusions impossible). Every URDF link is a body of the same name; the
  end-effector is the site :data:`EE_SITE` at the origin of ``arm_tool_link``: equal to the URDF
  kinematics within 1e-6 m (tested at 200 random configurations; about 1e-16 m).
* Collision filter = PyBullet's: MuJoCo's own parent filter is disabled and every URDF
  parent–child pair plus ``SELF_COLLISION_EXCLUDED_PAIRS`` is an explicit exclude (MuJoCo's filter
  would keep arm_1 vs torso_lift_link, whose weld parent is the world). Fixed links never collide
  with each other, the floor or obstacles (MuJoCo skips geoms welded to the same body, the world).
  The floor is TiagoSim's box (top face z = 0); obstacles are static world geoms named as the boxes.
* Gravity 0; friction 0.25 (Bullet multiplies two 0.5 defaults, MuJoCo takes the larger value).

The servo (:class:`MujocoPhysicsSettings` defaults), as PyBullet's ``preset_velocities`` servo:

* Before every physics step the joint velocities are set to the clipped targets (the preset), and
  the bias (Coriolis/centrifugal) forces at that state are fed forward as ``qfrc_applied``
  (``mj_step1`` / ``mj_step2``): what the 500 N·m motor spends holding the velocity in free space
  (a few N·m). Free-space motion is then exactly Δq = Δt·u (measured 1.6e-14 rad over 500 steps).
  Without the feed-forward the preset drifts by up to 1.3e-2 rad per episode (kv = 5).
* The velocity actuators (kv = :data:`DEFAULT_KV`, force range ±``motor_force`` = 500 N·m) produce
  no force at the start of a preset step; they matter only with ``preset_velocities=False``.
* Integrator ``Euler`` (semi-implicit), not ``implicitfast``: with the preset the actuator force is
  zero, so nothing is stiff and explicit Euler is stable (the anchor's instability came from kv
  forces). ``implicitfast`` adds h·kv to the mass matrix *after* the constraint solver, so the servo
  overrides contacts: sustained pushes (below) sank 9.3 / 3.5–6.1 mm (kv 50), 26 / 11–14 mm
  (kv 500) and 86–95 mm with tunnelling (kv 5000) at 200 Hz (reaching / shelf), against 8.4 /
  1.3–3.1 mm with Euler. Servo mode without preset (implicitfast, kv 500) tracks to 1.2 mm.
* Physics rate 4 × the control rate (:data:`SUBSTEPS`): reaching 100 Hz, shelf 400 Hz. Without
  speculative contacts the penetration is about one substep's travel: the shelf at 200 Hz sank
  1.27 mm at 0.3 m/s (PyBullet 0.97 mm), at 400 Hz 0.64 mm; reaching at 100 Hz 14.1 mm (PyBullet
  14.6–15.8 mm; 200 Hz: 8.4 mm at twice the cost).
* Contacts: solref time constant one physics step (MuJoCo's "refsafe" clamp to two steps off;
  with two steps the torso push sank 21.6 instead of 8.4 mm at 200 Hz), damping ratio 1, solimp
  (0.99, 0.9999, 1 mm): close to PyBullet's hard contacts with ERP 0.9.
* Joint limits as TiagoSim: before every substep each target is clipped to
  ``[(lower − q)·f, (upper − q)·f]``, a joint found outside afterwards is put on the limit with
  zero velocity (MuJoCo's own soft limits stay on, as PyBullet's do).
* Determinism: warm-starting is off and ``restore`` is ``mj_resetData``, so the state (q, q̇) fixes
  the step: the same start and commands give bit-identical trajectories, alone or in lock-step.

Measured against TiagoSim (tests/test_mujoco_sim.py; the push measures as benchmarks/bench_tiago.py):

* free space, 500 steps of smooth random commands from mid-range: end-effector ≤ 0.46 mm (25 Hz)
  and ≤ 0.31 mm (100 Hz), joints ≤ 1.1e-3 / 0.9e-3 rad; the whole difference is PyBullet's own
  drift from Δq = Δt·u;
* sustained push, deepest penetration (MuJoCo vs PyBullet): torso column at 0.3 / 1 m/s 14.1 /
  14.1 vs 14.6 / 15.8 mm; shelf board at 0.3 / 1 / 3 m/s 0.64 / 1.50 / 1.50 vs 0.97 / 3.03 / 3.03
  mm; the end-effector never reaches the far side of the board or the inside of the column;
* ``robot_contacts(d)`` reports every pair within ``d`` (MuJoCo's collision pass with a temporary
  margin), with TiagoSim's names; PyBullet's ``getContactPoints`` returns positive distances only
  within ≈ 3 mm, so with the 1 cm start clearance MuJoCo rejects more draws (of 300 draws from the
  central 80 % with the shelf, 48 accepted by PyBullet only; 38 of them keep arm_1's housing 3 mm
  above the column top, a gap that no motion of the arm changes);
* speed (benchmarks/bench_mujoco.py): before :class:`Lockstep`, one world 1.9× (reaching) and
  1.7× (shelf) PyBullet's env steps/s, ten worlds 1.25× and 1.4×; with it (one NumPy operation per
  substep over all worlds) 40 worlds 2.2×, TiagoVecEnv of 10/20/40 copies 1.4/2.0/2.2× per CPU-second
  (loaded machine, docs/tiago.md). MuJoCo's own 4 substeps (5.5–7 µs each) now bound it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco  # type: ignore[import-untyped]  # (no stubs or py.typed; pyproject.toml is not this module's to change)
import numpy as np

from taskexp.envs.tiago.geometry import StaticBox
from taskexp.envs.tiago.sim import (
    MAX_START_DRAWS,
    MOTOR_FORCE,
    START_CLEARANCE,
    Camera,
    Contact,
    PhysicsSettings,
    TiagoSim,
    with_exclusions,
)
from taskexp.errors import TaskexpError
from taskexp.robots.profile import ArmProfile
from taskexp.robots.tiago_model import SELF_COLLISION_EXCLUDED_PAIRS, TIAGO_V0, TiagoModel
from taskexp.robots.urdf import TIAGO_EE_LINK, UrdfRobot

#: Physics steps per control step when the simulator is given PyBullet's :class:`PhysicsSettings`
#: or none: 4 (reaching 100 Hz, shelf 400 Hz; see the module docstring for the measurements).
SUBSTEPS = 4

#: Velocity-actuator gain kv (N·m·s/rad) of every arm joint.
DEFAULT_KV = 50.0

#: Contact solref (time constant in s, damping ratio); a time constant of ``None`` means one
#: physics step (with MuJoCo's "refsafe" clamp to two steps disabled).
DEFAULT_TIMECONST: float | None = None
DEFAULT_DAMPRATIO = 1.0

#: Contact solimp (dmin, dmax, width, midpoint, power).
DEFAULT_SOLIMP = (0.99, 0.9999, 0.001, 0.5, 2.0)

#: Sliding friction of every geom. PyBullet's default lateral friction is 0.5 per body and
#: Bullet multiplies the two (0.25); MuJoCo takes the larger of the two geoms' values.
FRICTION = 0.25

#: Name of the end-effector site (at the origin of ``arm_tool_link``).
EE_SITE = "ee"

#: Name of the floor geom (the same box as :class:`TiagoSim`'s floor: top face at z = 0).
FLOOR = StaticBox("floor", np.array([0.0, 0.0, -0.01]), np.array([3.0, 3.0, 0.01]), (0.82, 0.8, 0.76, 1.0))


@dataclass(frozen=True)
class MujocoPhysicsSettings:
    """How MuJoCo integrates a TIAGo world.

    :param frequency: physics rate in Hz; a whole multiple of the control rate.
    :param kv: velocity-actuator gain of every arm joint, N·m·s/rad.
    :param motor_force: actuator force range ``±motor_force`` N·m.
    :param preset_velocities: set the joint velocities to the (clipped) targets before every
        physics step, as :class:`~taskexp.envs.tiago.sim.PhysicsSettings` does for PyBullet.
    :param timeconst: contact solref time constant in s (``None``: one physics step).
    :param dampratio: contact solref damping ratio.
    :param solimp: contact solimp.
    :param integrator: MuJoCo integrator name (``implicitfast``, ``Euler``, ``implicit``, ``RK4``).
    """

    frequency: float
    kv: float = DEFAULT_KV
    motor_force: float = MOTOR_FORCE
    preset_velocities: bool = True
    timeconst: float | None = DEFAULT_TIMECONST
    dampratio: float = DEFAULT_DAMPRATIO
    solimp: tuple[float, float, float, float, float] = DEFAULT_SOLIMP
    integrator: str = "Euler"
    bias_compensation: bool = True

    def __post_init__(self):
        for name in ("frequency", "kv", "motor_force", "dampratio"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise TaskexpError(f"{name} must be a positive number, got {value!r}")
        if self.timeconst is not None and (not np.isfinite(self.timeconst) or self.timeconst <= 0):
            raise TaskexpError(f"timeconst must be a positive number of s or None, got {self.timeconst!r}")
        if self.integrator not in INTEGRATORS:
            raise TaskexpError(f"integrator must be one of {sorted(INTEGRATORS)}, got {self.integrator!r}")

    def substeps(self, control_frequency: float) -> int:
        """Physics steps per control step; an error unless the rates divide."""
        return PhysicsSettings(self.frequency).substeps(control_frequency)

    @classmethod
    def from_pybullet(cls, physics: PhysicsSettings, control_frequency: float) -> MujocoPhysicsSettings:
        """The MuJoCo counterpart of PyBullet settings: the same motor force and preset, the physics
        rate :data:`SUBSTEPS` times the control rate (PyBullet's own rate is not taken over: one
        40 ms MuJoCo step per reaching control step lets contacts sink centimetres deep)."""
        return cls(frequency=SUBSTEPS * float(control_frequency), motor_force=physics.motor_force,
                   preset_velocities=physics.preset_velocities)


INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER, "RK4": mujoco.mjtIntegrator.mjINT_RK4,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


def _urdf_for_mujoco(path: Path) -> str:
    """The URDF text with a ``<mujoco>`` compiler element: keep fixed-joint links as bodies of their
    own (``fusestatic="false"``) so that every URDF link keeps its name, drop visual geoms."""
    text = path.read_text(encoding="utf-8").replace("package://", "")
    meshdir = f' meshdir="{path.parent.resolve()}/"' if "<mesh" in text else ""
    element = f'<mujoco><compiler fusestatic="false" discardvisual="true" autolimits="true"{meshdir}/></mujoco>'
    patched, count = re.subn(r"(<robot\b[^>]*>)", lambda match: match.group(1) + element, text, count=1)
    if count != 1:
        raise TaskexpError(f"{path}: no <robot> element")
    return patched


def _parent_child_pairs(robot: UrdfRobot) -> list[tuple[str, str]]:
    return [(joint.parent, joint.child) for joint in robot.model.joints]


def build_spec(robot: UrdfRobot, physics: MujocoPhysicsSettings, obstacles: Sequence[StaticBox] = (),
               excluded_pairs: Sequence[tuple[str, str]] = SELF_COLLISION_EXCLUDED_PAIRS,
               ee_link: str = TIAGO_EE_LINK) -> mujoco.MjSpec:
    """The MuJoCo model of a TIAGo world: robot (from its URDF), floor, static obstacle boxes,
    a velocity actuator per arm joint, the end-effector site and PyBullet's collision filter
    (``excluded_pairs``: the model's always-overlapping link pairs)."""
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(Path(str(robot.urdf))))
    spec.option.timestep = 1.0 / physics.frequency
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = INTEGRATORS[physics.integrator]
    # One source of truth for the self-collision filter: the explicit excludes below (PyBullet's
    # parent–child rule), not MuJoCo's own parent filter (which spares arm_1 vs the fixed torso).
    disable = mujoco.mjtDisableBit.mjDSBL_FILTERPARENT | mujoco.mjtDisableBit.mjDSBL_WARMSTART
    if physics.timeconst is None:
        disable |= mujoco.mjtDisableBit.mjDSBL_REFSAFE
    spec.option.disableflags |= int(disable)
    for box in (FLOOR, *obstacles):
        spec.worldbody.add_geom(name=box.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(box.half_extents),
                                pos=list(box.centre), rgba=list(box.rgba))
    timeconst = 1.0 / physics.frequency if physics.timeconst is None else physics.timeconst
    for geom in spec.geoms:
        geom.solref = [timeconst, physics.dampratio]
        geom.solimp = list(physics.solimp)
        geom.friction = [FRICTION, 0.0, 0.0]
        geom.condim = 3
    spec.body(ee_link).add_site(name=EE_SITE, pos=[0.0, 0.0, 0.0])
    for parent, child in _parent_child_pairs(robot):
        spec.add_exclude(bodyname1=parent, bodyname2=child)
    for first, second in excluded_pairs:
        spec.add_exclude(bodyname1=first, bodyname2=second)
    for name in robot.joint_names:
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_velocity(kv=physics.kv)
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-physics.motor_force, physics.motor_force]
    return spec


class MujocoTiagoSim:
    """One MuJoCo world: the floor, the robot and static obstacles (a counterpart of :class:`TiagoSim`).

    :param robot: kinematic model of the simulated URDF (joint names, limits, action limits).
    :param control_frequency: control rate in Hz (one :func:`drive` call is one control step).
    :param physics: MuJoCo settings, or PyBullet's :class:`PhysicsSettings` (translated by
        :meth:`MujocoPhysicsSettings.from_pybullet`).
    :param obstacles: static boxes that collide with the arm (e.g. the shelf).
    :param marker_radius: radius of the goal marker in pictures, m.
    :param model: the robot profile or the TIAGo model ``robot`` was built from (default v0), as for
        :class:`TiagoSim`: its always-overlapping link pairs are excluded from collision (fixed links never
        collide: MuJoCo skips geoms welded to one body), its ``ee_link`` carries the site :data:`EE_SITE`.
    """

    def __init__(self, robot: UrdfRobot, control_frequency: float,
                 physics: MujocoPhysicsSettings | PhysicsSettings | None = None,
                 obstacles: Sequence[StaticBox] = (), marker_radius: float = 0.1,
                 model: TiagoModel | ArmProfile = TIAGO_V0):
        if physics is None:
            physics = MujocoPhysicsSettings.from_pybullet(PhysicsSettings(control_frequency), control_frequency)
        elif isinstance(physics, PhysicsSettings):
            physics = MujocoPhysicsSettings.from_pybullet(physics, control_frequency)
        self.robot = robot
        self.physics: MujocoPhysicsSettings = physics
        self.control_frequency = float(control_frequency)
        self.substeps = physics.substeps(control_frequency)
        self.lower = robot.joint_limits.lower.copy()
        self.upper = robot.joint_limits.upper.copy()
        self.action_limits = robot.action_limits.copy()
        self.obstacles = tuple(obstacles)
        self.marker_radius = float(marker_radius)
        self.tiago_model = model
        self.profile: ArmProfile = with_exclusions(model.profile if isinstance(model, TiagoModel) else model)
        self.spec = build_spec(robot, physics, self.obstacles, self.profile.self_collision_excluded_pairs or (),
                               self.profile.ee_link)
        self.model: mujoco.MjModel = self.spec.compile()
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        order = [(self.model.joint(name).qposadr[0], self.model.joint(name).dofadr[0], self.model.actuator(name).id)
                 for name in robot.joint_names]
        sizes = (self.model.nq, self.model.nv, self.model.nu)
        if sizes != (robot.n,) * 3 or order != [(i, i, i) for i in range(robot.n)]:
            raise TaskexpError(f"{robot.urdf}: MuJoCo's joints must be the {robot.n} arm joints in order "
                               "(movable joints off the arm chain are not supported)")
        self._ee_site = self.model.site(EE_SITE).id
        self._lockstep: Lockstep | None = None  # drive()'s arrays for the worlds last driven with this one first
        self._static_names = {self.model.geom(box.name).id: box.name for box in (FLOOR, *self.obstacles)}
        self._fresh = False  # whether positions-dependent quantities (site, geoms) match qpos
        self._picture_sim: TiagoSim | None = None
        self.restore()

    # ---- world -----------------------------------------------------------------------

    def link_of_geom(self, geom: int) -> str:
        """The URDF link (robot geoms) or obstacle name of a geom."""
        return self._static_names.get(geom) or self.model.body(self.model.geom_bodyid[geom]).name

    def body_names(self) -> dict[int, str]:
        """Geom id → name of the body it belongs to in :class:`TiagoSim`'s terms (``robot``,
        ``floor``, obstacle names)."""
        return {geom: self._static_names.get(geom, "robot") for geom in range(self.model.ngeom)}

    def restore(self) -> None:
        """Back to the freshly built world: zero angles and velocities, idle motors."""
        mujoco.mj_resetData(self.model, self.data)
        self._fresh = False

    # ---- state -----------------------------------------------------------------------

    def set_motors(self, velocities: Sequence[float] | np.ndarray) -> None:
        """Velocity targets of the arm actuators (rad/s)."""
        self.data.ctrl[:] = np.asarray(velocities, dtype=float)

    def joint_angles(self) -> np.ndarray:
        """Current arm joint angles in rad, shape ``(7,)``."""
        return self.data.qpos.copy()

    def joint_velocities(self) -> np.ndarray:
        """Current arm joint velocities in rad/s, shape ``(7,)``."""
        return self.data.qvel.copy()

    def set_joint_angles(self, q: Sequence[float] | np.ndarray) -> None:
        """Teleport the arm to ``q`` with zero velocity."""
        self.data.qpos[:] = np.asarray(q, dtype=float).reshape(self.robot.n)
        self.data.qvel[:] = 0.0
        self._fresh = False

    def _kinematics(self) -> None:
        if not self._fresh:
            mujoco.mj_kinematics(self.model, self.data)
            self._fresh = True

    def ee_position(self) -> np.ndarray:
        """End-effector (the profile's ``ee_link`` origin, the site :data:`EE_SITE`) in the world frame, m."""
        self._kinematics()
        return self.data.site_xpos[self._ee_site].copy()

    # ---- collision queries -----------------------------------------------------------

    def robot_contacts(self, max_distance: float = 0.0) -> list[Contact]:
        """Contacts of the robot with other bodies or its own non-excluded links whose distance
        is at most ``max_distance`` (negative: penetration), after a fresh collision pass.

        Names as :class:`TiagoSim` reports them: ``robot_link`` the moving (arm) link,
        ``other_body`` ``robot`` (then ``other_link`` is a link name), ``floor`` or an obstacle
        name (then ``other_link`` is ``"-1"``)."""
        self._kinematics()
        margin = max(float(max_distance), 0.0)
        model, data = self.model, self.data
        saved = model.geom_margin.copy()
        model.geom_margin[:] = margin / 2  # MuJoCo adds both geoms' margins
        try:
            mujoco.mj_collision(model, data)
        finally:
            model.geom_margin[:] = saved
        contacts = []
        for index in range(data.ncon):
            contact = data.contact[index]
            if contact.dist > max_distance:
                continue
            contacts.append(self._named(int(contact.geom[0]), int(contact.geom[1]), float(contact.dist)))
        return contacts

    def _named(self, first: int, second: int, distance: float) -> Contact:
        robot_first = first not in self._static_names and self.model.geom_bodyid[first] != 0
        moving = self.model.body_weldid[self.model.geom_bodyid]
        if not robot_first or (second not in self._static_names and moving[first] == 0 < moving[second]):
            first, second = second, first
        link = self.link_of_geom(first)
        if second in self._static_names:
            return Contact(link, self._static_names[second], "-1", distance)
        return Contact(link, "robot", self.link_of_geom(second), distance)

    def configuration_is_free(self, q: Sequence[float] | np.ndarray, clearance: float = START_CLEARANCE) -> bool:
        """Whether ``q`` keeps ``clearance`` from every obstacle and non-excluded link (the arm is left at ``q``)."""
        self.set_joint_angles(q)
        return all(contact.distance >= clearance for contact in self.robot_contacts(clearance))

    def sample_free_configuration(self, rng: np.random.Generator, fraction: float,
                                  clearance: float = START_CLEARANCE) -> np.ndarray:
        """Uniform over the central ``fraction`` of each joint range, rejecting configurations
        closer than ``clearance`` to a collision (the draws of :meth:`TiagoSim.sample_free_configuration`)."""
        for _ in range(MAX_START_DRAWS):
            q = self.robot.sample_configurations(rng, 1, fraction)[0]
            if self.configuration_is_free(q, clearance):
                return q
        raise TaskexpError(f"no collision-free configuration in {MAX_START_DRAWS} draws")

    # ---- pictures (PyBullet's TinyRenderer on a mirror of the scene) ---------------------

    def _pictures(self) -> TiagoSim:
        if self._picture_sim is None:
            self._picture_sim = TiagoSim(self.robot, self.control_frequency, PhysicsSettings(self.control_frequency),
                                         self.obstacles, self.marker_radius, model=self.tiago_model)
        self._picture_sim.set_joint_angles(self.joint_angles())
        return self._picture_sim

    def add_visual_sphere(self, position: Sequence[float], radius: float, rgba: Sequence[float]) -> int:
        """A visual-only marker in pictures (see :meth:`TiagoSim.add_visual_sphere`)."""
        return self._pictures().add_visual_sphere(position, radius, rgba)

    def draw_trace(self, positions: np.ndarray, max_spheres: int = 200) -> None:
        """An end-effector path in pictures (see :meth:`TiagoSim.draw_trace`)."""
        self._pictures().draw_trace(positions, max_spheres)

    def render_image(self, width: int, height: int, camera: Camera,
                     goal: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """An RGB image of the current configuration, drawn by PyBullet's TinyRenderer from a
        kinematic mirror of this world (MuJoCo's renderer needs an OpenGL context)."""
        return self._pictures().render_image(width, height, camera, goal)

    # ---- lifetime --------------------------------------------------------------------

    def close(self) -> None:
        """Release the picture mirror (the MuJoCo model and data are freed with the object)."""
        if self._picture_sim is not None:
            self._picture_sim.close()
            self._picture_sim = None

    # ---- the servo (used by drive) ---------------------------------------------------

    def _clamp(self) -> None:
        q = self.data.qpos
        if (q < self.lower).any() or (q > self.upper).any():
            for j in np.flatnonzero((q < self.lower) | (q > self.upper)):
                self._put_on_limit(int(j), float(self.lower[j] if q[j] < self.lower[j] else self.upper[j]))

    def _physics_step(self, targets: np.ndarray) -> None:
        data = self.data
        if self.physics.preset_velocities:
            data.qvel[:] = targets
        data.ctrl[:] = targets
        if self.physics.bias_compensation:
            mujoco.mj_step1(self.model, data)
            data.qfrc_applied[:] = data.qfrc_bias
            mujoco.mj_step2(self.model, data)
        else:
            mujoco.mj_step(self.model, data)
        self._fresh = False

    def _positions(self) -> np.ndarray:
        return self.data.qpos

    def _put_on_limit(self, joint: int, angle: float) -> None:
        self.data.qpos[joint] = angle
        self.data.qvel[joint] = 0.0
        self._fresh = False


def drive(sims: Sequence[MujocoTiagoSim], commands: np.ndarray) -> np.ndarray:
    """Track joint-velocity commands for one control step in every world, in lock-step: the
    semantics of :func:`taskexp.envs.tiago.sim.drive` (commands clipped to the action limits;
    before each physics substep the targets clipped so that the substep cannot carry a joint past
    a limit; a joint that overran its limit anyway put back onto it with zero velocity). All
    worlds must share robot, physics settings and control rate (the caller's duty).

    The worlds of one call are stepped by a :class:`Lockstep` kept on the first world (built on the
    first call with these worlds, reused while the same worlds come in the same order): the
    clipping and clamping are one NumPy operation per substep over all worlds, into preallocated
    arrays, and each world's substep is two MuJoCo calls and four array copies.

    :return: joint angles after the control step, shape ``(len(sims), 7)``.
    """
    first = sims[0]
    key = tuple(map(id, sims))
    lockstep = first._lockstep
    if lockstep is None or lockstep.key != key:
        lockstep = first._lockstep = Lockstep(sims)
    return lockstep.step(commands)


class Lockstep:
    """Several MuJoCo worlds stepped together by :func:`drive` (the worlds' arrays looked up once).

    MuJoCo's ``MjData`` arrays (``qpos``, ``qvel``, ...) are views of memory that lives as long as
    the data does (``mj_resetData`` keeps it), so they are taken once here. Holding the worlds also
    keeps their ids (the :attr:`key`) from being reused while this object exists.
    """

    def __init__(self, sims: Sequence[MujocoTiagoSim]):
        first = sims[0]
        self.sims = tuple(sims)
        self.key = tuple(map(id, sims))
        n, count = first.robot.n, len(sims)
        self.substeps, self.rate = first.substeps, first.physics.frequency
        self.lower, self.upper, self.limits = first.lower, first.upper, first.action_limits
        self.lower_rate, self.upper_rate = self.lower * self.rate, self.upper * self.rate
        self.fast = first.physics.preset_velocities and first.physics.bias_compensation
        self.worlds = [(sim.model, sim.data, sim.data.qpos, sim.data.qvel, sim.data.ctrl, sim.data.qfrc_applied,
                        sim.data.qfrc_bias) for sim in sims]
        self.commands, self.q, self.q_rate, self.low, self.high, self.targets = (np.zeros((count, n)) for _ in range(6))
        self.below, self.above = np.empty((count, n), dtype=bool), np.empty((count, n), dtype=bool)

    def step(self, commands: np.ndarray) -> np.ndarray:
        """One control step of every world (:func:`drive`); the joint angles afterwards, a new array."""
        q, low, high, targets, rate = self.q, self.low, self.high, self.targets, self.rate
        np.clip(np.asarray(commands, dtype=float).reshape(q.shape), -self.limits, self.limits, out=self.commands)
        for row, world in zip(q, self.worlds, strict=True):
            row[:] = world[2]
        self._onto_limits()
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2  # looked up per call (tests wrap them)
        for _ in range(self.substeps):
            np.multiply(q, rate, out=self.q_rate)  # bounds lower·f − q·f, upper·f − q·f (MujocoTiagoSim's own)
            np.subtract(self.lower_rate, self.q_rate, out=low)
            np.subtract(self.upper_rate, self.q_rate, out=high)
            np.maximum(self.commands, low, out=targets)
            np.minimum(targets, high, out=targets)
            if self.fast:
                for world, target, row in zip(self.worlds, targets, q, strict=True):
                    model, data, qpos, qvel, ctrl, applied, bias = world
                    qvel[:] = target  # the preset (see MujocoTiagoSim._physics_step)
                    ctrl[:] = target
                    step1(model, data)
                    applied[:] = bias
                    step2(model, data)
                    row[:] = qpos
            else:
                for sim, target, row in zip(self.sims, targets, q, strict=True):
                    sim._physics_step(target)
                    row[:] = sim.data.qpos
            self._onto_limits()
        for sim in self.sims:
            sim._fresh = False
        return q.copy()

    def _onto_limits(self) -> None:
        """Put joints that lie outside their range back onto the limit (zero velocity)."""
        q, below, above = self.q, self.below, self.above
        if np.less(q, self.lower, out=below).any() or np.greater(q, self.upper, out=above).any():
            np.greater(q, self.upper, out=above)  # (not computed where the first test decided)
            for i, j in zip(*np.nonzero(below | above), strict=True):
                q[i, j] = self.lower[j] if below[i, j] else self.upper[j]
                self.sims[i]._put_on_limit(int(j), float(q[i, j]))
