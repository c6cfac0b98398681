"""The project's own TIAGo URDFs, one generator for two versioned models (:class:`TiagoModel`).

* **v0** (:data:`TIAGO_V0`, robot ``tiago``): the single-arm TIAGo frames of
  ``taskexp/data/tiago_arm.json`` → ``taskexp/data/tiago.urdf``. Stored runs depend on it: its
  text must never change.
* **v1** (:data:`TIAGO_DUAL_RIGHT`, robot ``tiago-dual-right``): the right arm of TIAGo++ on the
  dual-arm torso, from ``taskexp/data/tiago_dual_right_arm.json`` (numbers transcribed from
  the public tiago_dual_description / tiago_description, each with its file and macro) →
  ``taskexp/data/tiago_dual_right.urdf``. Its link and joint names are v0's (``arm_1_link`` …
  ``arm_7_link``, ``arm_tool_link``, ``torso_lift_link``, ...), so every consumer works
  unchanged; PAL's names are ``arm_right_1_link`` … ``arm_right_7_link``,
  ``arm_right_tool_link`` (``pal_names`` in the facts file). Its torso primitives come from the
  facts file (the dual column box, base-plate boxes, and boxes and a shoulder-housing cylinder
  fitted to PAL's torso collision meshes).

No TIAGo model ships with PyBullet and none may be downloaded, so this module writes them
(regenerate both with ``python -m taskexp.robots.tiago_model``). The module-level constants
(:data:`FIXED_LINKS`, :data:`SELF_COLLISION_EXCLUDED_PAIRS`, :data:`ARM_JOINT_EFFORT`,
:data:`URDF_PATH`, ...) describe v0. Sources of every v0 number (details in ``docs/tiago.md``):

* **tiago_arm.json** (public TIAGo description): the torso joint frames, the seven arm
  joint frames and axes, the tool frame, the torso column box, the mobile-base cylinder
  envelope and the base height above the floor.
* **thesis, Tables A.9 / A.11**: joint position limits and joint velocity (action) limits,
  written into each ``<limit>``.
* **own choices** (constants below): the torso lift height :data:`TORSO_LIFT_HEIGHT`, the
  collision primitives (capsules along each arm segment, a sphere at the wrist, boxes for
  the torso), masses and inertias, the motor effort limit, colours.

Link tree: ``base_footprint`` (floor level, URDF root and world frame) → ``base_link``
(mobile-base cylinder) → ``torso_fixed_link`` (column box) → ``torso_lift_link`` (upper
torso box and shoulder bracket, held at :data:`TORSO_LIFT_HEIGHT` by a *fixed* joint) →
``arm_1_link`` … ``arm_7_link`` (revolute) → ``arm_tool_link`` (end-effector point, fixed).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Sequence

import numpy as np

from taskexp.errors import ConfigError
from taskexp.robots.arm import ArmProfile, file_sha256
from taskexp.robots.urdf import UrdfRobot

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
ARM_FACTS_PATH = DATA_DIR / "tiago_arm.json"
URDF_PATH = DATA_DIR / "tiago.urdf"

#: Torso lift extension in m, held fixed (own choice inside the public range [0, 0.35]):
#: high enough that the shoulder (arm_1/arm_2 housings) swings above the torso column.
TORSO_LIFT_HEIGHT = 0.20

#: Gap (m) between the floor and the bottom of the mobile-base cylinder (own choice: keeps
#: the fixed base out of contact with the floor so no contact is ever computed there).
BASE_GROUND_CLEARANCE = 0.01

#: Motor effort limit written into every arm joint's ``<limit effort>`` (N·m) and used as
#: the velocity motors' maximum force (own choice: a stiff velocity servo, well above the
#: real arm's tens of N·m, so commands are tracked closely; see taskexp.envs.tiago).
ARM_JOINT_EFFORT = 500.0

#: Collision radius (m) of each arm link's capsule, links 1–7 (own choice: housings of
#: roughly the real arm's 9–11 cm diameter, tapering towards the wrist).
ARM_LINK_RADII = (0.05, 0.05, 0.05, 0.045, 0.04, 0.04, 0.035)

#: Mass (kg) of each arm link 1–7 (own choice, of the order of the real arm's 1–2 kg per
#: housing and lighter wrist links); inertias are those of the enclosing solid primitives.
ARM_LINK_MASSES = (1.7, 1.8, 2.0, 1.4, 1.2, 0.4, 0.3)

#: Upper-torso box on ``torso_lift_link``: x extent in the torso frame (the part behind
#: the shoulder; the shoulder housing in front of x = −0.02 is free for the arm to swing)
#: and height above the link origin (own choice).
UPPER_TORSO_X_RANGE = (-0.115, -0.02)
UPPER_TORSO_TOP = 0.05

#: Shoulder bracket on ``torso_lift_link`` joining the upper torso to the top of the arm_1
#: housing (own choice): width along y (m) and its clearance above the housing (m).
SHOULDER_BRACKET_WIDTH = 0.15
SHOULDER_BRACKET_GAP = 0.005

#: Link pairs whose primitives overlap in *every* configuration because the link between
#: them is shorter than their radii (arm_2: 9 cm between two 5 cm housings; arm_6: the
#: zero-length wrist). Simulations disable collisions between them (the real housings nest).
SELF_COLLISION_EXCLUDED_PAIRS = (("arm_1_link", "arm_3_link"), ("arm_5_link", "arm_7_link"))

#: Links that never move relative to each other (collisions among them are disabled).
FIXED_LINKS = ("base_footprint", "base_link", "torso_fixed_link", "torso_lift_link")

COLOURS = {
    "dark": "0.25 0.25 0.27 1",
    "white": "0.92 0.92 0.92 1",
    "black": "0.12 0.12 0.12 1",
    "grey": "0.6 0.6 0.62 1",
}
ARM_LINK_COLOURS = ("white", "black", "white", "black", "white", "black", "grey")

DUAL_RIGHT_FACTS_PATH = DATA_DIR / "tiago_dual_right_arm.json"
DUAL_RIGHT_URDF_PATH = DATA_DIR / "tiago_dual_right.urdf"

#: Torso lift extension of robot v1 in m (own choice inside [0, 0.35]): PAL's own fixed-torso
#: height (``fixed_torso`` in torso_dual.urdf.xacro: "half its range"); puts the shoulder at
#: 0.89 m, the middle of the shelf heights 0.5–1.3 m (docs/tiago.md, robot v1).
DUAL_RIGHT_TORSO_LIFT_HEIGHT = 0.175

#: Goal ball of robot v0's reaching task (own choice, Table A.9 says "a spherical region in front of
#: the robot"): centred 0.6 m ahead of the base centre, 0.25 m to the arm's (right) side,
#: 0.85 m above the floor, radius 0.2 m. Every point is reachable collision-free (tested).
GOAL_BALL_V0 = ((0.6, -0.25, 0.85), 0.2)

#: Goal ball of robot v1 (the TIAGo++ right arm): :data:`GOAL_BALL_V0` moved with the shoulder. The v0
#: ball's centre lies (0.507, −0.264, −0.078) m from the v0 shoulder (arm_1 joint, (0.093, 0.014, 0.928));
#: the same offset from the v1 shoulder (−0.036, −0.190, 0.893) gives (0.47, −0.45, 0.81), radius 0.2 m as
#: before. The v0 ball itself reaches x = 0.8 m, beyond the v1 arm's 0.76 m (docs/tiago.md).
GOAL_BALL_V1 = ((0.47, -0.45, 0.81), 0.2)


@dataclass(frozen=True)
class TiagoModel:
    """One versioned TIAGo model: where its facts and URDF live and what a simulation needs.

    :param name: robot registry name (``taskexp.robots.load(name)``).
    :param version: model version (0: single-arm TIAGo frames; 1: TIAGo++ right arm).
    :param facts_path: the JSON facts file the URDF is generated from.
    :param urdf_path: the committed generated URDF.
    :param fixed_links: links that never move relative to each other (no collisions among them,
        with the floor or with static obstacles).
    :param self_collision_excluded_pairs: non-adjacent link pairs whose primitives overlap in
        every configuration (collisions between them disabled).
    :param joint_effort: ``<limit effort>`` of every arm joint and the velocity motors' force, N·m.
    :param ee_link: the end-effector link.
    :param torso_lift_height: the fixed torso lift extension, m.
    :param robot_name: the URDF's ``<robot name>``.
    :param goal_ball: ``(centre, radius)`` of the goal ball of the reaching task of its version (TIAGo reaching,
        :func:`taskexp.envs.tiago.geometry.reach_goal_region`; ``reach`` on ``--robot tiago``), m.
    :param link_radii: capsule radius of each arm link 1–7, m.
    :param link_masses: mass of each arm link 1–7, kg (``None``: the facts' ``mass_kg``).
    """

    name: str
    version: int
    facts_path: Path
    urdf_path: Path
    fixed_links: tuple[str, ...]
    self_collision_excluded_pairs: tuple[tuple[str, str], ...]
    joint_effort: float
    ee_link: str
    torso_lift_height: float
    robot_name: str
    goal_ball: tuple[tuple[float, float, float], float]
    link_radii: tuple[float, ...] = ARM_LINK_RADII
    link_masses: tuple[float, ...] | None = None

    @property
    def profile(self):
        """This model as the simulators' :class:`~taskexp.robots.arm.ArmProfile`: its fixed links,
        excluded pairs, end-effector and joint effort (the motors' force), the robot built by
        ``taskexp.robots.load(name)``, and the thesis' goal ball of the reaching task of its version."""
        return ArmProfile(name=self.name, urdf_path=self.urdf_path, ee_link=self.ee_link,
                          fixed_links=self.fixed_links,
                          self_collision_excluded_pairs=self.self_collision_excluded_pairs,
                          motor_force=self.joint_effort, registry_name=self.name,
                          goal_ball=self.goal_ball,
                          sha256=file_sha256(self.urdf_path))


#: Robot v0: the single-arm TIAGo frames of tiago_arm.json (``taskexp/data/tiago.urdf``; stored runs use it).
TIAGO_V0 = TiagoModel(name="tiago", version=0, facts_path=ARM_FACTS_PATH, urdf_path=URDF_PATH,
                      fixed_links=FIXED_LINKS, self_collision_excluded_pairs=SELF_COLLISION_EXCLUDED_PAIRS,
                      joint_effort=ARM_JOINT_EFFORT, ee_link="arm_tool_link", torso_lift_height=TORSO_LIFT_HEIGHT,
                      robot_name="tiago_like", goal_ball=GOAL_BALL_V0, link_masses=ARM_LINK_MASSES)

#: Robot v1: the right arm of TIAGo++ on the dual-arm torso (``taskexp/data/tiago_dual_right.urdf``).
#: Excluded pairs: overlapping in every one of 20,000 random configurations (PyBullet getClosestPoints;
#: docs/tiago.md): the same two short-link pairs as v0.
TIAGO_DUAL_RIGHT = TiagoModel(name="tiago-dual-right", version=1, facts_path=DUAL_RIGHT_FACTS_PATH,
                              urdf_path=DUAL_RIGHT_URDF_PATH, fixed_links=FIXED_LINKS,
                              self_collision_excluded_pairs=(("arm_1_link", "arm_3_link"),
                                                             ("arm_5_link", "arm_7_link")),
                              joint_effort=ARM_JOINT_EFFORT, ee_link="arm_tool_link",
                              torso_lift_height=DUAL_RIGHT_TORSO_LIFT_HEIGHT, robot_name="tiago_dual_right_arm",
                              goal_ball=GOAL_BALL_V1)

#: The models by registry name.
MODELS: dict[str, TiagoModel] = {model.name: model for model in (TIAGO_V0, TIAGO_DUAL_RIGHT)}


def tiago_dual_right(control_dt: float = 1 / 25, **kwargs) -> UrdfRobot:
    """Robot v1: the right arm of TIAGo++ on the dual-arm torso (``taskexp/data/tiago_dual_right.urdf``).

    Joint frames from the public TIAGo++ description, joint and action limits the thesis'
    (Table A.9, the same as :func:`taskexp.robots.urdf.tiago`), end-effector ``arm_tool_link`` (link names as
    :func:`~taskexp.robots.urdf.tiago`), positions in the ``base_footprint`` frame; default Δt = 1/25 s.
    See :data:`TIAGO_DUAL_RIGHT` and docs/tiago.md.
    """
    kwargs.setdefault("name", TIAGO_DUAL_RIGHT.name)
    return UrdfRobot(TIAGO_DUAL_RIGHT.urdf_path, TIAGO_DUAL_RIGHT.ee_link, control_dt=control_dt, **kwargs)


def load_arm_facts(path: Path = ARM_FACTS_PATH) -> dict:
    """The kinematic facts (public TIAGo frames, thesis limits) the model is built from."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def _fmt(values: Sequence[float] | float) -> str:
    values = [values] if isinstance(values, (int, float)) else values
    return " ".join(_number(v) for v in values)


def _number(value: float) -> str:
    text = f"{float(value):.9f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _radians(degrees: Sequence[float]) -> list[float]:
    return [math.radians(v) for v in degrees]


def _rpy_aligning_z(direction: np.ndarray) -> tuple[float, float, float]:
    """Roll-pitch-yaw (URDF convention) of a frame whose z axis points along ``direction``."""
    x, y, z = direction / np.linalg.norm(direction)
    pitch = math.atan2(math.hypot(x, y), z)  # rotate z about y by pitch, then about z by yaw
    yaw = math.atan2(y, x) if math.hypot(x, y) > 1e-12 else 0.0
    return 0.0, pitch, yaw


@dataclass(frozen=True)
class Primitive:
    """A collision/visual primitive in a link frame.

    :param kind: ``box``, ``cylinder``, ``capsule`` or ``sphere``.
    :param xyz: origin of the primitive in the link frame.
    :param rpy: orientation (the cylinder/capsule axis is the primitive's z axis).
    :param size: box edge lengths; ``(radius, length)`` for cylinders and capsules
        (length between the hemisphere centres); ``(radius,)`` for spheres.
    """

    kind: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    size: tuple[float, ...]

    def geometry(self) -> str:
        if self.kind == "box":
            return f'<box size="{_fmt(self.size)}"/>'
        if self.kind in ("cylinder", "capsule"):
            return f'<{self.kind} radius="{_number(self.size[0])}" length="{_number(self.size[1])}"/>'
        return f'<sphere radius="{_number(self.size[0])}"/>'

    def inertia(self, mass: float) -> tuple[float, float, float]:
        """Principal moments (ixx, iyy, izz) of the solid primitive (a capsule as its
        enclosing cylinder of length ``length + 2r``)."""
        if self.kind == "box":
            a, b, c = self.size
            return mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12
        if self.kind == "sphere":
            moment = 0.4 * mass * self.size[0] ** 2
            return moment, moment, moment
        radius, length = self.size
        length = length + (2 * radius if self.kind == "capsule" else 0.0)
        transverse = mass * (3 * radius**2 + length**2) / 12
        return transverse, transverse, 0.5 * mass * radius**2


def segment_capsule(start: Sequence[float], end: Sequence[float], radius: float) -> Primitive:
    """Capsule whose axis runs from ``start`` to ``end`` (a sphere if they coincide)."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(b - a))
    if length < 1e-9:
        return Primitive("sphere", _point(a), (0.0, 0.0, 0.0), (radius,))
    return Primitive("capsule", _point((a + b) / 2), _rpy_aligning_z(b - a), (radius, length))


def _point(xyz: np.ndarray) -> tuple[float, float, float]:
    return float(xyz[0]), float(xyz[1]), float(xyz[2])


def _link(name: str, primitives: Sequence[Primitive], mass: float, colour: str | None) -> str:
    """A link whose visual and collision geometry are ``primitives``; the inertia is that
    of the first primitive (the link's main body) carrying the whole ``mass``."""
    lines = [f'  <link name="{name}">']
    if primitives:
        main = primitives[0]
        ixx, iyy, izz = main.inertia(mass)
        lines += [
            "    <inertial>",
            f'      <origin xyz="{_fmt(main.xyz)}" rpy="{_fmt(main.rpy)}"/>',
            f'      <mass value="{_number(mass)}"/>',
            f'      <inertia ixx="{_number(ixx)}" ixy="0" ixz="0" iyy="{_number(iyy)}" iyz="0" izz="{_number(izz)}"/>',
            "    </inertial>",
        ]
        for primitive in primitives:
            for tag in ("visual", "collision"):
                lines += [
                    f"    <{tag}>",
                    f'      <origin xyz="{_fmt(primitive.xyz)}" rpy="{_fmt(primitive.rpy)}"/>',
                    f"      <geometry>{primitive.geometry()}</geometry>",
                ]
                if tag == "visual" and colour:
                    lines.append(f'      <material name="{colour}"/>')
                lines.append(f"    </{tag}>")
    else:
        # A massless frame link: tiny inertia keeps PyBullet's defaults (1 kg, 1 kg·m²) out.
        lines += [
            "    <inertial>",
            '      <origin xyz="0 0 0" rpy="0 0 0"/>',
            f'      <mass value="{_number(mass)}"/>',
            '      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>',
            "    </inertial>",
        ]
    lines.append("  </link>")
    return "\n".join(lines)


def _joint(name: str, kind: str, parent: str, child: str, xyz: Sequence[float], rpy: Sequence[float],
           axis: Sequence[float] | None = None, limit: tuple[float, float, float, float] | None = None) -> str:
    lines = [
        f'  <joint name="{name}" type="{kind}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>',
    ]
    if axis is not None:
        lines.append(f'    <axis xyz="{_fmt(axis)}"/>')
    if limit is not None:
        lower, upper, velocity, effort = limit
        lines.append(f'    <limit lower="{_number(lower)}" upper="{_number(upper)}" '
                     f'velocity="{_number(velocity)}" effort="{_number(effort)}"/>')
    lines.append("  </joint>")
    return "\n".join(lines)


def _header(model: TiagoModel, torso_lift_height: float) -> list[str]:
    if model.version == 0:
        return ['<?xml version="1.0"?>',
                "<!-- Generated by `python -m taskexp.robots.tiago_model` from taskexp/data/tiago_arm.json;",
                "     do not edit by hand. Joint frames: public TIAGo description; joint and velocity limits:",
                f"     thesis Tables A.9/A.11; torso lift held at {_number(torso_lift_height)} m; collision",
                "     primitives, masses and efforts: this project's choices (docs/tiago.md). -->",
                f'<robot name="{model.robot_name}">']
    return ['<?xml version="1.0"?>',
            "<!-- Generated by `python -m taskexp.robots.tiago_model` from taskexp/data/tiago_dual_right_arm.json;",
            f"     do not edit by hand. Robot v{model.version} ({model.name}): the right arm of TIAGo++ on the",
            "     dual-arm torso, joint frames and masses from the public description (pal-robotics/tiago_dual_robot,",
            "     tiago_robot; reflect=1, tiago_dual=1, wrist-2010); joint and velocity limits: thesis Tables",
            f"     A.9/A.11; torso lift held at {_number(torso_lift_height)} m; collision primitives and efforts: this",
            "     project's choices (docs/tiago.md). Link names as robot v0; PAL's are arm_right_N_link. -->",
            f'<robot name="{model.robot_name}">']


#: Primitives of base_link, torso_fixed_link and torso_lift_link.
TorsoShapes = tuple[list[Primitive], list[Primitive], list[Primitive]]


def _base_and_column(torso: dict) -> tuple[Primitive, np.ndarray, dict]:
    """The mobile-base cylinder (base_link frame: from just above the floor up), and the torso column's
    centre in ``torso_fixed_link`` (given in base_link coordinates) with its facts."""
    cylinder = torso["base_cylinder_m"]
    base_shape = Primitive("cylinder", (0.0, 0.0, BASE_GROUND_CLEARANCE + cylinder["height"] / 2
                                        - torso["base_link_height_above_floor_m"]),
                           (0.0, 0.0, 0.0), (cylinder["radius"], cylinder["height"]))
    column = torso["torso_column_box_m"]
    return base_shape, np.subtract(column["center_in_base_link"], torso["torso_fixed_joint"]["xyz"]), column


def _torso_v0(facts: dict, lift_z: float, model: TiagoModel) -> TorsoShapes:
    """Base, column and upper-torso primitives of robot v0 (single-arm TIAGo)."""
    joints = facts["joints"]
    base_shape, column_centre, column = _base_and_column(facts["torso"])
    column_shape = Primitive("box", tuple(column_centre), (0.0, 0.0, 0.0), tuple(column["size"]))
    # Upper torso on torso_lift_link: from the column top up to UPPER_TORSO_TOP, behind the shoulder.
    column_top = column_centre[2] + column["size"][2] / 2 - lift_z  # in torso_lift_link
    bottom = column_top + 0.005
    x0, x1 = UPPER_TORSO_X_RANGE
    upper_shape = Primitive("box", ((x0 + x1) / 2, 0.0, (bottom + UPPER_TORSO_TOP) / 2), (0.0, 0.0, 0.0),
                            (x1 - x0, column["size"][1], UPPER_TORSO_TOP - bottom))
    # Shoulder bracket: from the upper torso's front over the arm_1 housing, whose top it clears.
    shoulder = joints[0]["xyz"]
    bracket_bottom = shoulder[2] + model.link_radii[0] + SHOULDER_BRACKET_GAP
    bracket_x = (x1, shoulder[0] + model.link_radii[0])
    bracket_centre = ((bracket_x[0] + bracket_x[1]) / 2, shoulder[1], (bracket_bottom + UPPER_TORSO_TOP) / 2)
    bracket_shape = Primitive("box", bracket_centre,
                              (0.0, 0.0, 0.0), (bracket_x[1] - bracket_x[0], SHOULDER_BRACKET_WIDTH,
                                                UPPER_TORSO_TOP - bracket_bottom))
    return [base_shape], [column_shape], [upper_shape, bracket_shape]


def _box_from_ranges(box: dict) -> Primitive:
    (x0, x1), (y0, y1), (z0, z1) = box["x"], box["y"], box["z"]
    return Primitive("box", ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2), (0.0, 0.0, 0.0), (x1 - x0, y1 - y0, z1 - z0))


def _torso_v1(facts: dict, lift_z: float, model: TiagoModel) -> TorsoShapes:
    """Base, column and lifting-torso primitives of robot v1 (TIAGo++ dual torso), all from the facts file:
    the base cylinder as v0; on ``torso_fixed_link`` the dual column box (first: it carries the mass) and
    the two base-plate boxes; on ``torso_lift_link`` the fitted core, top plate, neck and right shoulder housing."""
    del lift_z  # the dual torso's primitives are given in the lift link's own frame
    torso = facts["torso"]
    base_shape, column_centre, column = _base_and_column(torso)
    fixed_shapes = [Primitive("box", _point(column_centre), (0.0, 0.0, 0.0), tuple(column["size"]))]
    fixed_shapes += [Primitive("box", tuple(plate["center_in_torso_fixed_link"]), (0.0, 0.0, 0.0), tuple(plate["size"]))
                     for plate in torso["torso_base_plate_boxes_m"]]
    lift_shapes = [_box_from_ranges(box) for box in torso["torso_lift_boxes_m"]]
    housing = torso["right_shoulder_housing_cylinder_m"]
    lift_shapes.append(Primitive("cylinder", tuple(housing["center_in_torso_lift_link"]), (0.0, 0.0, 0.0),
                                 (housing["radius"], housing["length"])))
    return [base_shape], fixed_shapes, lift_shapes


def generate_urdf(facts: dict | None = None, torso_lift_height: float | None = None,
                  model: TiagoModel | None = None) -> str:
    """The URDF text of a TIAGo model (default robot v0; deterministic: same facts → same text).

    :param facts: kinematic facts (default: the model's facts file).
    :param torso_lift_height: the fixed lift extension, m (default: the model's).
    :param model: :data:`TIAGO_V0` (default) or :data:`TIAGO_DUAL_RIGHT`.
    """
    model = model if model is not None else TIAGO_V0
    facts = facts if facts is not None else load_arm_facts(model.facts_path)
    torso_lift_height = model.torso_lift_height if torso_lift_height is None else torso_lift_height
    torso = facts["torso"]
    lift = torso["torso_lift_joint"]
    if not lift["range_m"][0] <= torso_lift_height <= lift["range_m"][1]:
        raise ConfigError("torso_lift_height", f"must lie in {lift['range_m']} m, got {torso_lift_height}")
    limits = facts["thesis_limits"]
    joints = facts["joints"]
    base_height = torso["base_link_height_above_floor_m"]
    fixed_joint = torso["torso_fixed_joint"]
    lift_z = lift["xyz"][2] + torso_lift_height
    build_torso = _torso_v0 if model.version == 0 else _torso_v1
    base_shapes, fixed_shapes, lift_shapes = build_torso(facts, lift_z, model)
    masses = model.link_masses if model.link_masses is not None else tuple(j["mass_kg"] for j in joints)

    parts = _header(model, torso_lift_height)
    parts += [f'  <material name="{name}"><color rgba="{rgba}"/></material>' for name, rgba in COLOURS.items()]
    parts.append(_link("base_footprint", (), 0.001, None))
    parts.append(_joint("base_footprint_joint", "fixed", "base_footprint", "base_link", (0, 0, base_height), (0, 0, 0)))
    parts.append(_link("base_link", base_shapes, 30.0, "dark"))
    parts.append(_joint("torso_fixed_joint", "fixed", "base_link", "torso_fixed_link", fixed_joint["xyz"],
                        _radians(fixed_joint["rpy"])))
    parts.append(_link("torso_fixed_link", fixed_shapes, 10.0, "white"))
    parts.append(_joint("torso_lift_joint", "fixed", "torso_fixed_link", "torso_lift_link",
                        (lift["xyz"][0], lift["xyz"][1], lift_z), _radians(lift["rpy"])))
    parts.append(_link("torso_lift_link", lift_shapes, 5.0, "white"))

    parent = facts["chain_parent"]
    lower, upper, velocity = limits["lower_rad"], limits["upper_rad"], limits["action_limits_rad_per_s"]
    for i, joint in enumerate(joints):
        child = joint["name"].replace("_joint", "_link")
        parts.append(_joint(joint["name"], "revolute", parent, child, joint["xyz"], _radians(joint["rpy"]),
                            joint["axis"], (lower[i], upper[i], velocity[i], model.joint_effort)))
        segment_end = joints[i + 1]["xyz"] if i + 1 < len(joints) else facts["tool_joint"]["xyz"]
        shape = segment_capsule((0.0, 0.0, 0.0), segment_end, model.link_radii[i])
        parts.append(_link(child, (shape,), masses[i], ARM_LINK_COLOURS[i]))
        parent = child
    tool = facts["tool_joint"]
    parts.append(_joint(tool["name"], "fixed", tool["parent"], model.ee_link, tool["xyz"], _radians(tool["rpy"])))
    parts.append(_link(model.ee_link, (), 0.001, None))
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def write_urdf(path: Path | None = None, model: TiagoModel | None = None) -> Path:
    """Regenerate a committed URDF file (default: robot v0's ``taskexp/data/tiago.urdf``)."""
    model = model if model is not None else TIAGO_V0
    target = Path(path) if path is not None else model.urdf_path
    target.write_text(generate_urdf(model=model), encoding="utf-8")
    return target


def write_urdfs() -> list[Path]:
    """Regenerate the URDF files of every model in :data:`MODELS`."""
    return [write_urdf(model=model) for model in MODELS.values()]


if __name__ == "__main__":  # pragma: no cover
    for written in write_urdfs():
        print(f"wrote {written}")
