"""The project's own TIAGo-like URDF, generated from ``taskexp/data/tiago_arm.json``.

No TIAGo model ships with PyBullet and none may be downloaded, so this module writes one
(``taskexp/data/tiago.urdf``; regenerate with ``python -m taskexp.robots.tiago_model``).
Sources of every number (details in ``docs/tiago.md``):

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


def generate_urdf(facts: dict | None = None, torso_lift_height: float = TORSO_LIFT_HEIGHT) -> str:
    """The URDF text of the TIAGo-like robot (deterministic: same facts → same text)."""
    facts = facts if facts is not None else load_arm_facts()
    torso = facts["torso"]
    lift = torso["torso_lift_joint"]
    if not lift["range_m"][0] <= torso_lift_height <= lift["range_m"][1]:
        raise ConfigError("torso_lift_height", f"must lie in {lift['range_m']} m, got {torso_lift_height}")
    limits = facts["thesis_limits"]
    joints = facts["joints"]
    base_height = torso["base_link_height_above_floor_m"]
    fixed_joint = torso["torso_fixed_joint"]

    # Mobile-base envelope: the cylinder from just above the floor up (base_link frame).
    cylinder = torso["base_cylinder_m"]
    base_shape = Primitive("cylinder", (0.0, 0.0, BASE_GROUND_CLEARANCE + cylinder["height"] / 2 - base_height),
                           (0.0, 0.0, 0.0), (cylinder["radius"], cylinder["height"]))
    # Torso column: the box given in base_link coordinates, moved into torso_fixed_link.
    column = torso["torso_column_box_m"]
    column_centre = np.subtract(column["center_in_base_link"], fixed_joint["xyz"])
    column_shape = Primitive("box", tuple(column_centre), (0.0, 0.0, 0.0), tuple(column["size"]))
    # Upper torso on torso_lift_link: from the column top up to UPPER_TORSO_TOP, behind the shoulder.
    lift_z = lift["xyz"][2] + torso_lift_height
    column_top = column_centre[2] + column["size"][2] / 2 - lift_z  # in torso_lift_link
    bottom = column_top + 0.005
    x0, x1 = UPPER_TORSO_X_RANGE
    upper_shape = Primitive("box", ((x0 + x1) / 2, 0.0, (bottom + UPPER_TORSO_TOP) / 2), (0.0, 0.0, 0.0),
                            (x1 - x0, column["size"][1], UPPER_TORSO_TOP - bottom))
    # Shoulder bracket: from the upper torso's front over the arm_1 housing, whose top it clears.
    shoulder = joints[0]["xyz"]
    bracket_bottom = shoulder[2] + ARM_LINK_RADII[0] + SHOULDER_BRACKET_GAP
    bracket_x = (x1, shoulder[0] + ARM_LINK_RADII[0])
    bracket_centre = ((bracket_x[0] + bracket_x[1]) / 2, shoulder[1], (bracket_bottom + UPPER_TORSO_TOP) / 2)
    bracket_shape = Primitive("box", bracket_centre,
                              (0.0, 0.0, 0.0), (bracket_x[1] - bracket_x[0], SHOULDER_BRACKET_WIDTH,
                                                UPPER_TORSO_TOP - bracket_bottom))

    parts = ['<?xml version="1.0"?>',
             "<!-- Generated by `python -m taskexp.robots.tiago_model` from taskexp/data/tiago_arm.json;",
             "     do not edit by hand. Joint frames: public TIAGo description; joint and velocity limits:",
             f"     thesis Tables A.9/A.11; torso lift held at {_number(torso_lift_height)} m; collision",
             "     primitives, masses and efforts: this project's choices (docs/tiago.md). -->",
             '<robot name="tiago_like">']
    parts += [f'  <material name="{name}"><color rgba="{rgba}"/></material>' for name, rgba in COLOURS.items()]
    parts.append(_link("base_footprint", (), 0.001, None))
    parts.append(_joint("base_footprint_joint", "fixed", "base_footprint", "base_link", (0, 0, base_height), (0, 0, 0)))
    parts.append(_link("base_link", (base_shape,), 30.0, "dark"))
    parts.append(_joint("torso_fixed_joint", "fixed", "base_link", "torso_fixed_link", fixed_joint["xyz"],
                        _radians(fixed_joint["rpy"])))
    parts.append(_link("torso_fixed_link", (column_shape,), 10.0, "white"))
    parts.append(_joint("torso_lift_joint", "fixed", "torso_fixed_link", "torso_lift_link",
                        (lift["xyz"][0], lift["xyz"][1], lift_z), _radians(lift["rpy"])))
    parts.append(_link("torso_lift_link", (upper_shape, bracket_shape), 5.0, "white"))

    parent = facts["chain_parent"]
    lower, upper, velocity = limits["lower_rad"], limits["upper_rad"], limits["action_limits_rad_per_s"]
    for i, joint in enumerate(joints):
        child = joint["name"].replace("_joint", "_link")
        parts.append(_joint(joint["name"], "revolute", parent, child, joint["xyz"], _radians(joint["rpy"]),
                            joint["axis"], (lower[i], upper[i], velocity[i], ARM_JOINT_EFFORT)))
        segment_end = joints[i + 1]["xyz"] if i + 1 < len(joints) else facts["tool_joint"]["xyz"]
        shape = segment_capsule((0.0, 0.0, 0.0), segment_end, ARM_LINK_RADII[i])
        parts.append(_link(child, (shape,), ARM_LINK_MASSES[i], ARM_LINK_COLOURS[i]))
        parent = child
    tool = facts["tool_joint"]
    parts.append(_joint(tool["name"], "fixed", tool["parent"], "arm_tool_link", tool["xyz"], _radians(tool["rpy"])))
    parts.append(_link("arm_tool_link", (), 0.001, None))
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def write_urdf(path: Path = URDF_PATH) -> Path:
    """Regenerate the committed URDF file."""
    Path(path).write_text(generate_urdf(), encoding="utf-8")
    return Path(path)


if __name__ == "__main__":  # pragma: no cover
    print(f"wrote {write_urdf()}")
