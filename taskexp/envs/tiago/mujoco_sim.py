"""A MuJoCo physics backend for the TIAGo tasks (issue 17): :class:`MujocoTiagoSim` and :func:`drive`.

A drop-in counterpart of :class:`taskexp.envs.tiago.sim.TiagoSim` for what the task layer calls on
``self.sim`` (``restore``, ``set_joint_angles``, ``joint_angles``/``joint_velocities``, ``drive``
with joint-limit clamping over several worlds, ``ee_position``, ``robot_contacts``,
``configuration_is_free``, ``sample_free_configuration``, ``render_image``/``draw_trace``), built
from the same URDF (``robot.urdf``, i.e. ``taskexp/data/tiago.urdf``) and the same
:class:`StaticBox` obstacles through ``mujoco.MjSpec``. The constructor mirrors TiagoSim's.

Wiring (issue 17): ``TiagoEnv(physics="mujoco")`` builds this simulator and drives with this
module's :func:`drive` (``TiagoEnv.drive``, also used by ``TiagoVecEnv``, which takes the
end-effector positions from :func:`end_effectors`); runs select it with ``RunConfig.physics`` /
``--physics mujoco`` (docs/tiago.md, "MuJoCo backend"). Not carried over:

* The PyBullet-only settings (``solver_iterations``, ``contact_erp``) have no meaning here;
  ``physics_frequency`` of a PyBullet :class:`PhysicsSettings` is not taken over (substeps, below).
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
  The floor is the plane of TiagoSim's floor box top (z = 0: the same contacts above it, 0.5–0.7 µs
  per physics step cheaper); obstacles are static world geoms named as the boxes.
* Movable joints off the arm chain (the Panda's two prismatic fingers) are removed, which welds their links
  to their parents at joint position 0, where PyBullet starts them. PyBullet holds them there with its
  default velocity motors, which a contact can push: over 2,000 random full-speed Panda steps (157 in
  contact) a finger moved at most 6.7 mm in PyBullet; in MuJoCo it does not move. The end-effector never
  depends on them.
* Gravity 0; friction 0.25 (Bullet multiplies two 0.5 defaults, MuJoCo takes the larger value).

The native servo (``servo="native"``, the default; :class:`BatchLockstep`):

* A velocity servo that MuJoCo solves itself: joint damping ``D`` = :data:`SERVO_DAMPING` on every
  arm joint and the force ``D·u`` as ``qfrc_applied``, i.e. ``D·(u − q̇)``, integrated by MuJoCo 4's
  ``discrete`` integrator, which solves the constraints in the metric ``M + h·D``: contacts and
  joint limits are computed *against* the servo (``implicitfast`` and ``Euler`` add ``h·D`` after the
  constraint solve, so a stiff servo overrides contacts; velocity actuators with kv ≥ 5,000 went
  unstable under ``discrete``, joint damping of any size does not). In free space q̇ = u after every
  physics step within ``|c|/D`` (c the bias forces): Δq = Δt·u within 5.3e-6 rad over 500 steps. No
  preset, no feed-forward, no Python between substeps: one ``mujoco.batch.Batch.step`` per control
  step for all worlds, which also computes the position stage at the new state (the end-effector
  sites; the next step starts from it). The servo force is not bounded (PyBullet's 500 N·m): what
  stops the arm are constraints.
* Joint limits: before the control step each target is clipped to ``[(lower − q)/Δt, (upper − q)/Δt]``
  (free motion reaches a limit at most at the step's end: the same end point as the python servo's
  per-substep clip), MuJoCo's limit rows are as stiff as the contacts, and a joint found outside its
  range after the step is put on the limit with zero velocity.
* Contacts: solref time constant :data:`RIGID_TIMECONST` (refsafe off; under ``discrete`` the rigid
  limit: a violation is removed in one step), damping ratio 1, solimp (0.99, 0.9999, 1 mm).
* Physics steps per control step (:data:`SUBSTEPS_FREE`, :data:`SUBSTEPS_OBSTACLES`): penetration is
  about one physics step's travel of a surface point not yet in contact. Reaching 1 (25 Hz): sustained
  torso push 9.8 / 12.5 mm against PyBullet's 14.6 / 15.8 mm; at 2 substeps 0 / 6.4 mm, with
  PyBullet's speed ratio of the batched rollout down from 4.4–8.5× to 4.25× (separate runs). Shelf 4
  (400 Hz): board push touching without penetration / 1.3 mm against PyBullet's 0.97 / 3.03 mm (at 1
  and 2 substeps about 2.9 / 5.5 and 1.5 / 2.8 mm, measured while tuning). MuJoCo's speculative
  contacts (``speculative``) changed none of these figures (they act only on geoms that move farther
  than their own size, not on a sliding contact) and cost 35 % of a physics step: off.
* Full-speed bang-bang commands (every joint at its limit velocity, random signs, held 1 s; 8 episodes
  of 8 s): reaching at 1 substep 12.8 % of steps in contact, mean penetration 6.9 mm, 95th percentile
  23.8 mm, deepest 34.5 mm, against PyBullet's 13.4 %, 0.53 mm, 1.1 mm, 19.4 mm (PyBullet's solver has
  speculative contact margins; at 2 substeps MuJoCo's are 3.8 / 11.3 / 13.6 mm); shelf deepest 2.4
  against 3.9 mm. Nothing passes through: the column is 23 cm, the base 54 cm thick.

The python servo (``servo="python"``, kept for comparison and for ``preset_velocities=False``;
:class:`Lockstep`): PyBullet's ``preset_velocities`` servo by hand, 4 substeps (reaching 100 Hz,
shelf 400 Hz), integrator Euler, velocity actuators (kv 50, ±500 N·m), solref one physics step:

* Before every physics step the joint velocities are set to the clipped targets (the preset), and
  the bias (Coriolis/centrifugal) forces at that state are fed forward as ``qfrc_applied``
  (``mj_step1`` / ``mj_step2``): free-space motion is exactly Δq = Δt·u (1.6e-14 rad over 500 steps).
* Targets clipped before every substep to ``[(lower − q)·f, (upper − q)·f]``; sustained pushes:
  torso 14.1 / 14.1 mm, shelf board 0.64 / 1.50 / 1.50 mm (0.3 / 1 / 3 m/s).
* Cost: two MuJoCo calls and four array copies per world and substep from Python.

Both servos, measured against TiagoSim (tests/test_mujoco_sim.py; the pushes as benchmarks/bench_tiago.py):

* free space, 500 steps of smooth random commands from mid-range: end-effector ≤ 0.46 mm (25 Hz)
  and ≤ 0.31 mm (100 Hz), joints ≤ 1.11e-3 / 0.88e-3 rad; the whole difference is PyBullet's own
  drift from Δq = Δt·u;
* the end-effector never reaches the far side of a board or the inside of the column;
* ``robot_contacts(d)`` reports every pair within ``d`` (MuJoCo's collision pass with a temporary
  margin, speculative contacts off), with TiagoSim's names; PyBullet's ``getContactPoints`` returns
  positive distances only within ≈ 3 mm, so with the 1 cm start clearance MuJoCo rejects more draws
  (of 300 draws from the central 80 % with the shelf, 48 accepted by PyBullet only; 38 of them keep
  arm_1's housing 3 mm above the column top, a gap that no motion of the arm changes);
* determinism: warm-starting is off and ``restore`` is ``mj_resetData``, so the state (q, q̇) fixes
  the step: the same start and commands give bit-identical trajectories, alone or in lock-step;
* speed: benchmarks/bench_mujoco.py and docs/tiago.md ("MuJoCo backend", "Speed").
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

#: The two servos (:attr:`MujocoPhysicsSettings.servo`). ``native``: a velocity servo that MuJoCo
#: solves itself (joint damping of gain :data:`SERVO_DAMPING` towards the target, in the ``discrete``
#: integrator's metric, so contacts and limits are solved against it), one C call per control step
#: for all worlds (:class:`BatchLockstep`). ``python``: the preset/feed-forward hook between
#: ``mj_step1`` and ``mj_step2`` of every substep (:class:`Lockstep`; the backend before issue 17's
#: speed work, kept for comparison).
SERVOS = ("native", "python")

#: Physics steps per control step of the native servo when the simulator is given PyBullet's
#: :class:`PhysicsSettings` or none: 1 in a world without obstacles (reaching: 25 Hz; the torso column,
#: base and floor are at least 20 cm thick) and 4 with obstacles (the shelf's 2 cm boards: 400 Hz).
#: Penetration is about one physics step's travel (module docstring).
SUBSTEPS_FREE = 1
SUBSTEPS_OBSTACLES = 4

#: Physics steps per control step of the python servo (reaching 100 Hz, shelf 400 Hz).
SUBSTEPS = 4

#: Gain of the native servo, N·m·s/rad: the joint damping ``D`` whose force ``D·(u − q̇)`` pulls each
#: joint velocity to its target ``u``. After one physics step q̇ = u within about ``|c|/D`` (``c`` the
#: bias forces, a few N·m): 5e-6 rad of drift over 500 free-space steps (measured).
SERVO_DAMPING = 1e5

#: Velocity-actuator gain kv (N·m·s/rad) of every arm joint (python servo).
DEFAULT_KV = 50.0

#: Contact solref (time constant in s, damping ratio); a time constant of ``None`` means one
#: physics step for the python servo and :data:`RIGID_TIMECONST` for the native one (MuJoCo's
#: "refsafe" clamp disabled either way).
DEFAULT_TIMECONST: float | None = None
DEFAULT_DAMPRATIO = 1.0

#: Contact and joint-limit time constant of the native servo, s: under the ``discrete`` integrator
#: a time constant far below the step approaches a rigid constraint (violation removed in one step).
RIGID_TIMECONST = 1e-6

#: Contact solimp (dmin, dmax, width, midpoint, power).
DEFAULT_SOLIMP = (0.99, 0.9999, 0.001, 0.5, 2.0)

#: Threads of the native servo's :class:`mujoco.batch.Batch` (1: the caller's only; the figures of
#: issue 17 are per CPU-second, which threads do not raise).
THREADS = 1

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
    :param servo: ``native`` (joint-damping servo solved by MuJoCo, one C call per control step) or
        ``python`` (preset and feed-forward before every substep); see :data:`SERVOS`.
    :param damping: gain of the native servo (joint damping), N·m·s/rad.
    :param kv: velocity-actuator gain of every arm joint (python servo), N·m·s/rad.
    :param motor_force: actuator force range ``±motor_force`` N·m (python servo; the native servo's
        force is not bounded, contacts and limits are constraints solved against it).
    :param preset_velocities: python servo: set the joint velocities to the (clipped) targets before
        every physics step, as :class:`~taskexp.envs.tiago.sim.PhysicsSettings` does for PyBullet.
    :param timeconst: contact solref time constant in s (``None``: one physics step for the python
        servo, :data:`RIGID_TIMECONST` for the native one).
    :param dampratio: contact solref damping ratio.
    :param solimp: contact solimp.
    :param integrator: MuJoCo integrator name (``discrete``, ``Euler``, ``implicitfast``, ``implicit``,
        ``RK4``); ``None``: ``discrete`` for the native servo (the only one that solves the servo's
        damping together with the constraints), ``Euler`` for the python servo.
    :param bias_compensation: python servo: feed the bias forces forward as ``qfrc_applied``.
    :param speculative: MuJoCo's speculative contacts (contacts before impact for geoms that move
        farther than their own size within a step).
    """

    frequency: float
    servo: str = "native"
    damping: float = SERVO_DAMPING
    kv: float = DEFAULT_KV
    motor_force: float = MOTOR_FORCE
    preset_velocities: bool = True
    timeconst: float | None = DEFAULT_TIMECONST
    dampratio: float = DEFAULT_DAMPRATIO
    solimp: tuple[float, float, float, float, float] = DEFAULT_SOLIMP
    integrator: str | None = None
    bias_compensation: bool = True
    speculative: bool = False

    def __post_init__(self):
        if self.servo not in SERVOS:
            raise TaskexpError(f"servo must be one of {', '.join(SERVOS)}, got {self.servo!r}")
        for name in ("frequency", "damping", "kv", "motor_force", "dampratio"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise TaskexpError(f"{name} must be a positive number, got {value!r}")
        if self.timeconst is not None and (not np.isfinite(self.timeconst) or self.timeconst <= 0):
            raise TaskexpError(f"timeconst must be a positive number of s or None, got {self.timeconst!r}")
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise TaskexpError(f"integrator must be one of {sorted(INTEGRATORS)}, got {self.integrator!r}")
        if self.servo == "native" and self.integrator not in (None, "discrete"):
            raise TaskexpError("the native servo needs the discrete integrator (the others solve the "
                               f"constraints without the servo's damping), got {self.integrator!r}")

    @property
    def integrator_name(self) -> str:
        """The integrator used (``integrator``, or the servo's default)."""
        if self.integrator is not None:
            return self.integrator
        return "discrete" if self.servo == "native" else "Euler"

    def contact_timeconst(self) -> float:
        """The contact and limit solref time constant in s (``timeconst`` resolved)."""
        if self.timeconst is not None:
            return self.timeconst
        return RIGID_TIMECONST if self.servo == "native" else 1.0 / self.frequency

    def substeps(self, control_frequency: float) -> int:
        """Physics steps per control step; an error unless the rates divide."""
        return PhysicsSettings(self.frequency).substeps(control_frequency)

    @classmethod
    def from_pybullet(cls, physics: PhysicsSettings, control_frequency: float,
                      obstacles: bool = False) -> MujocoPhysicsSettings:
        """The MuJoCo counterpart of PyBullet settings (PyBullet's own rate is not taken over).

        With ``preset_velocities`` (PyBullet's default: every physics step starts at the target
        velocity) the native servo, which reaches the target within each step, at
        :data:`SUBSTEPS_FREE` or, in a world with ``obstacles``, :data:`SUBSTEPS_OBSTACLES` physics
        steps per control step; without it the python servo with carried-over velocities and the
        actuators' force range, at :data:`SUBSTEPS`.

        :param physics: PyBullet's settings (``motor_force``, ``preset_velocities`` are used).
        :param control_frequency: control rate in Hz.
        :param obstacles: whether the world has obstacles besides the robot and the floor.
        """
        if physics.preset_velocities:
            substeps = SUBSTEPS_OBSTACLES if obstacles else SUBSTEPS_FREE
            return cls(frequency=substeps * float(control_frequency), motor_force=physics.motor_force)
        return cls(frequency=SUBSTEPS * float(control_frequency), servo="python", motor_force=physics.motor_force,
                   preset_velocities=False)


INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER, "RK4": mujoco.mjtIntegrator.mjINT_RK4,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE}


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


def _arm_spec(robot: UrdfRobot) -> mujoco.MjSpec:
    """The robot's URDF as an ``MjSpec`` with only the arm chain's joints: a movable joint off the chain (the
    Panda's fingers) is removed, its link welded at joint position 0 (module docstring)."""
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(Path(str(robot.urdf))))
    removed = {joint.name for joint in spec.joints if joint.name not in robot.joint_names}
    for joint in [joint for joint in spec.joints if joint.name in removed]:
        spec.delete(joint)
    for equality in [equality for equality in spec.equalities if {equality.name1, equality.name2} & removed]:
        spec.delete(equality)  # a URDF <mimic> between removed joints (the Panda's second finger)
    return spec


def build_spec(robot: UrdfRobot, physics: MujocoPhysicsSettings, obstacles: Sequence[StaticBox] = (),
               excluded_pairs: Sequence[tuple[str, str]] = SELF_COLLISION_EXCLUDED_PAIRS,
               ee_link: str = TIAGO_EE_LINK) -> mujoco.MjSpec:
    """The MuJoCo model of a TIAGo world: robot (from its URDF), floor, static obstacle boxes,
    a velocity actuator per arm joint, the end-effector site and PyBullet's collision filter
    (``excluded_pairs``: the model's always-overlapping link pairs)."""
    spec = _arm_spec(robot)
    spec.option.timestep = 1.0 / physics.frequency
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = INTEGRATORS[physics.integrator_name]
    # One source of truth for the self-collision filter: the explicit excludes below (PyBullet's
    # parent–child rule), not MuJoCo's own parent filter (which spares arm_1 vs the fixed torso).
    disable = mujoco.mjtDisableBit.mjDSBL_FILTERPARENT | mujoco.mjtDisableBit.mjDSBL_WARMSTART
    if physics.timeconst is None:
        disable |= mujoco.mjtDisableBit.mjDSBL_REFSAFE
    spec.option.disableflags |= int(disable)
    if physics.speculative:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)
    # The floor as the plane of its box's top face (z = 0): the same contacts for everything above it
    # within ±3 m, and 0.5–0.7 µs per physics step cheaper than a box (measured).
    top = FLOOR.centre + [0.0, 0.0, FLOOR.half_extents[2]]
    spec.worldbody.add_geom(name=FLOOR.name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[*FLOOR.half_extents[:2], 0.1],
                            pos=list(top), rgba=list(FLOOR.rgba))
    for box in obstacles:
        spec.worldbody.add_geom(name=box.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(box.half_extents),
                                pos=list(box.centre), rgba=list(box.rgba))
    solref = [physics.contact_timeconst(), physics.dampratio]
    for geom in spec.geoms:
        geom.solref = solref
        geom.solimp = list(physics.solimp)
        geom.friction = [FRICTION, 0.0, 0.0]
        geom.condim = 3
    spec.body(ee_link).add_site(name=EE_SITE, pos=[0.0, 0.0, 0.0])
    for parent, child in _parent_child_pairs(robot):
        spec.add_exclude(bodyname1=parent, bodyname2=child)
    for first, second in excluded_pairs:
        spec.add_exclude(bodyname1=first, bodyname2=second)
    if physics.servo == "native":
        for name in robot.joint_names:  # the servo: D·(u − q̇) with D·u as qfrc_applied (BatchLockstep)
            joint = spec.joint(name)
            joint.damping = [physics.damping, 0.0, 0.0]
            joint.solref_limit = solref  # limits as stiff as contacts (the servo is in the solver's metric)
            joint.solimp_limit = list(physics.solimp)
        return spec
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
            physics = PhysicsSettings(control_frequency)
        if isinstance(physics, PhysicsSettings):
            physics = MujocoPhysicsSettings.from_pybullet(physics, control_frequency, bool(obstacles))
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
        order = [(self.model.joint(name).qposadr[0], self.model.joint(name).dofadr[0],
                  mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)) for name in robot.joint_names]
        sizes = (self.model.nq, self.model.nv, self.model.nu)
        actuators = robot.n if physics.servo == "python" else 0
        if sizes != (robot.n, robot.n, actuators) or order != [(i, i, i if actuators else -1) for i in range(robot.n)]:
            raise TaskexpError(f"{robot.urdf}: MuJoCo's joints must be the {robot.n} arm joints in order")
        self._ee_site = self.model.site(EE_SITE).id
        self._lockstep: Lockstep | BatchLockstep | None = None  # drive()'s state for the worlds last driven
        # with this one first. Native servo: after a drive the state lives in row `_row` of the batch of
        # `_owner` (a BatchLockstep), newer than `data` until pulled (`_pull`); a change of `data` here
        # marks the row stale in the owner (`_changed`), which overwrites it before its next step.
        self._owner: BatchLockstep | None = None
        self._row = 0
        self._synced = -1  # the owner's generation at which `data` and the row last agreed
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
        self._changed()

    def _pull(self) -> None:
        """Bring the state a BatchLockstep drove since into ``data`` (native servo)."""
        owner = self._owner
        if owner is not None and self._synced != owner.generation and self._row not in owner.stale:
            owner.copy_out(self._row, self.data)
            self._synced = owner.generation
            self._fresh = False

    def _changed(self) -> None:
        """``data`` was written here: the batch row (if any) is out of date."""
        self._fresh = False
        if self._owner is not None:
            self._owner.stale.add(self._row)

    # ---- state -----------------------------------------------------------------------

    def set_motors(self, velocities: Sequence[float] | np.ndarray) -> None:
        """Velocity targets of the servo (rad/s): the actuators' ``ctrl`` (python servo) or the
        damping servo's force ``D·u`` (native)."""
        self._pull()
        velocities = np.asarray(velocities, dtype=float)
        if self.physics.servo == "native":
            self.data.qfrc_applied[:] = self.physics.damping * velocities
        else:
            self.data.ctrl[:] = velocities
        self._changed()

    def joint_angles(self) -> np.ndarray:
        """Current arm joint angles in rad, shape ``(7,)``."""
        self._pull()
        return self.data.qpos.copy()

    def joint_velocities(self) -> np.ndarray:
        """Current arm joint velocities in rad/s, shape ``(7,)``."""
        self._pull()
        return self.data.qvel.copy()

    def set_joint_angles(self, q: Sequence[float] | np.ndarray) -> None:
        """Teleport the arm to ``q`` with zero velocity."""
        self._pull()
        self.data.qpos[:] = np.asarray(q, dtype=float).reshape(self.robot.n)
        self.data.qvel[:] = 0.0
        self._changed()

    def _kinematics(self) -> None:
        self._pull()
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
        saved, flags = model.geom_margin.copy(), model.opt.enableflags
        model.geom_margin[:] = margin / 2  # MuJoCo adds both geoms' margins
        model.opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)  # true distances only
        try:
            mujoco.mj_collision(model, data)
        finally:
            model.geom_margin[:] = saved
            model.opt.enableflags = flags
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
        self._changed()

    def _positions(self) -> np.ndarray:
        return self.data.qpos

    def _put_on_limit(self, joint: int, angle: float) -> None:
        self.data.qpos[joint] = angle
        self.data.qvel[joint] = 0.0
        self._changed()


def drive(sims: Sequence[MujocoTiagoSim], commands: np.ndarray) -> np.ndarray:
    """Track joint-velocity commands for one control step in every world, in lock-step: the
    semantics of :func:`taskexp.envs.tiago.sim.drive` (commands clipped to the action limits, then
    so that the motion cannot carry a joint past a limit; a joint that overran its limit anyway put
    back onto it with zero velocity). All worlds must share robot, physics settings and control rate
    (the caller's duty).

    The worlds of one call are stepped by a :class:`BatchLockstep` (native servo) or a
    :class:`Lockstep` (python servo) kept on the first world: built on the first call with these
    worlds, reused while the same worlds come in the same order.

    :param sims: the worlds.
    :param commands: joint-velocity commands, shape ``(len(sims), 7)``.
    :return: joint angles after the control step, shape ``(len(sims), 7)``.
    """
    first = sims[0]
    key = tuple(map(id, sims))
    lockstep = first._lockstep
    if lockstep is None or lockstep.key != key:
        lockstep = first._lockstep = (BatchLockstep if first.physics.servo == "native" else Lockstep)(sims)
    return lockstep.step(commands)


def end_effectors(sims: Sequence[MujocoTiagoSim], q: np.ndarray) -> np.ndarray:
    """End-effector positions of the worlds right after :func:`drive` returned ``q`` for them, shape
    ``(len(sims), 3)``: MuJoCo's site positions, computed by the native servo's batch at the new state
    (equal to the URDF kinematics within 1e-6 m, tested), else the URDF kinematics of ``q``.

    :param sims: the worlds of the last :func:`drive` call.
    :param q: the joint angles that call returned.
    """
    lockstep = sims[0]._lockstep
    if isinstance(lockstep, BatchLockstep) and not lockstep.stale and lockstep.key == tuple(map(id, sims)):
        return lockstep.site_xpos[:, lockstep.ee_site].copy()
    return sims[0].robot.fk(q)


class BatchLockstep:
    """Worlds of the native servo, stepped by one :class:`mujoco.batch.Batch` call per control step.

    One persistent batch (one MjData per world, a copy of the first world's model) holds the worlds'
    states while they are driven; each :class:`MujocoTiagoSim` copies its row back into its own
    ``data`` when it is next used on its own (:meth:`MujocoTiagoSim._pull`), and a world changed on
    its own (reset, teleport) or driven by another lockstep since has its row overwritten before the
    next step (:attr:`stale`). A control step is: the commands clipped to the action limits and to
    ``[(lower − q)/Δt, (upper − q)/Δt]`` (one NumPy operation each over all worlds), the servo force
    ``D·u`` written into the batch's ``qfrc_applied`` rows, one ``Batch.step`` of ``substeps``
    physics steps that also computes the position and velocity stages at the new state (so the
    end-effector sites are current and the next step starts from them), and joints outside their
    range put back onto the limit with zero velocity.

    :param sims: the worlds (one robot, physics settings and control rate).
    :param threads: threads of the batch (:data:`THREADS`).
    """

    def __init__(self, sims: Sequence[MujocoTiagoSim], threads: int = THREADS):
        from mujoco.batch import Batch  # type: ignore[import-untyped]

        first = sims[0]
        self.sims = tuple(sims)
        self.key = tuple(map(id, sims))
        #: Steps taken (a world's ``data`` is older than its row while its ``_synced`` differs).
        self.generation = 0
        #: Rows whose world changed on its own or joined another lockstep since (overwritten before a step).
        self.stale: set[int] = set(range(len(self.sims)))
        self.batch = Batch(first.model, len(self.sims), nthread=threads, persistent=True)
        self.qpos, self.qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self.time, self.qfrc_applied = self.batch.bind("time"), self.batch.bind("qfrc_applied")
        self.site_xpos = self.batch.bind("site_xpos")
        self.ee_site = first._ee_site
        self.substeps = first.substeps
        rate = first.control_frequency
        self.damping = first.physics.damping
        self.lower, self.upper, self.limits = first.lower, first.upper, first.action_limits
        self.rate, self.lower_rate, self.upper_rate = rate, first.lower * rate, first.upper * rate
        n, count = first.robot.n, len(self.sims)
        self.commands, self.q_rate, self.low, self.high = (np.zeros((count, n)) for _ in range(4))
        self.below, self.above = np.empty((count, n), dtype=bool), np.empty((count, n), dtype=bool)

    def copy_out(self, row: int, data: mujoco.MjData) -> None:
        """The state of ``row`` (time, joint angles and velocities, servo force) into ``data``.

        :param row: the world's row.
        :param data: its MjData.
        """
        data.time = float(self.time[row])
        data.qpos[:] = self.qpos[row]
        data.qvel[:] = self.qvel[row]
        data.qfrc_applied[:] = self.qfrc_applied[row]

    def _refresh_rows(self) -> None:
        """Overwrite the stale rows from their worlds' ``data`` and take the worlds (back)."""
        rows = sorted(self.stale)
        for row in rows:
            sim = self.sims[row]
            sim._pull()  # newer state from a lockstep that took it since
            if sim._owner is not None and sim._owner is not self:
                sim._owner.stale.add(sim._row)
            data = sim.data
            self.time[row] = data.time
            self.qpos[row] = data.qpos
            self.qvel[row] = data.qvel
            sim._owner, sim._row, sim._synced = self, row, self.generation
        self.stale.clear()
        self.batch.forward(rows, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def step(self, commands: np.ndarray) -> np.ndarray:
        """One control step of every world (:func:`drive`); the joint angles afterwards, a new array.

        :param commands: joint-velocity commands, shape ``(len(sims), 7)``.
        """
        if self.stale:
            self._refresh_rows()
        u, q, low, high = self.commands, self.qpos, self.low, self.high
        np.clip(np.asarray(commands, dtype=float).reshape(u.shape), -self.limits, self.limits, out=u)
        np.multiply(q, self.rate, out=self.q_rate)  # at most onto a limit within the control step
        np.subtract(self.lower_rate, self.q_rate, out=low)
        np.subtract(self.upper_rate, self.q_rate, out=high)
        np.clip(u, low, high, out=u)
        np.multiply(u, self.damping, out=self.qfrc_applied)
        self.batch.step(nstep=self.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL)
        self.generation += 1
        if np.less(q, self.lower, out=self.below).any() | np.greater(q, self.upper, out=self.above).any():
            self._onto_limits()
        return q.copy()

    def _onto_limits(self) -> None:
        """Put joints that lie outside their range back onto the limit (zero velocity)."""
        outside = self.below | self.above
        rows = np.flatnonzero(outside.any(axis=1))
        q, qvel = self.qpos, self.qvel
        q[rows] = np.clip(q[rows], self.lower, self.upper)
        qvel[rows] = np.where(outside[rows], 0.0, qvel[rows])
        self.batch.forward(rows, stage=mujoco.mjtStage.mjSTAGE_VEL)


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
