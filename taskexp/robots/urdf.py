"""URDF serial chains with batched forward kinematics and positional Jacobians.

A minimal URDF reader (:func:`parse_urdf`, ``xml.etree``) and :class:`UrdfRobot`, the
:class:`~taskexp.robots.base.Robot` of any serial revolute chain from the URDF's root link
to a named end-effector link (thesis eqs. 3.3–3.4 for a URDF robot).

Kinematics (no PyBullet anywhere in this module):

* A joint's child frame is ``parent · Trans(xyz) · RotXYZ(rpy) · Rot(axis, q)`` (the URDF
  convention; ``RotXYZ(r, p, y) = Rz(y) Ry(p) Rx(r)``, fixed axes).
* The revolute and continuous joints on the path root → end-effector are the actuated
  joints ``q`` (in path order). Fixed joints on the path are folded into constant
  transforms. A prismatic joint on the path is *held* at a fixed displacement (default 0,
  or ``fixed_positions={name: value}``) and folded in too. Movable joints off the path
  (e.g. the Panda's prismatic fingers) do not influence the end-effector and are ignored.
* Forward kinematics is a product of transforms over a leading batch axis: the only
  Python loop runs over the ≤ ~10 joints, never over configurations.
* The positional Jacobian is geometric: column ``i`` is ``z_i × (p_ee − p_i)``, with the
  world axis ``z_i`` and origin ``p_i`` of joint ``i``, all in the frame of the URDF root.

Every kinematics function accepts a NumPy array or a torch tensor (any dtype/device) of
shape ``(..., n)`` and returns the same kind; torch is imported only when a tensor is given.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.kinematics.arrays import array_namespace, is_torch
from taskexp.robots.base import Limits, Robot

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
ACTUATED_TYPES = ("revolute", "continuous")


# --------------------------------------------------------------------------------------
# URDF parsing
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF.

    :param name: joint name.
    :param type: ``revolute``, ``continuous``, ``prismatic``, ``fixed`` (others are rejected
        when they lie on a kinematic chain).
    :param parent: parent link name.
    :param child: child link name.
    :param xyz: origin translation in m.
    :param rpy: origin roll-pitch-yaw in rad (URDF fixed-axis XYZ convention).
    :param axis: unit joint axis in the joint frame.
    :param lower: lower position limit (rad or m), ``None`` if the URDF gives none.
    :param upper: upper position limit, ``None`` if the URDF gives none.
    :param velocity: velocity limit (rad/s or m/s), ``None`` if the URDF gives none.
    :param effort: effort limit (N·m or N), ``None`` if the URDF gives none.
    """

    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None


@dataclass(frozen=True)
class UrdfModel:
    """The link tree of a URDF: link names, joints, and the root link."""

    name: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    source: str = "<string>"
    _by_child: dict[str, UrdfJoint] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        self._by_child.update({joint.child: joint for joint in self.joints})

    @property
    def root_link(self) -> str:
        """The one link that is no joint's child."""
        roots = [link for link in self.links if link not in self._by_child]
        if len(roots) != 1:
            raise TaskexpError(f"{self.source}: expected one root link, found {roots or 'none'}")
        return roots[0]

    def joint(self, name: str) -> UrdfJoint:
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise TaskexpError(f"{self.source}: no joint named {name!r}")

    def path_to(self, link: str) -> list[UrdfJoint]:
        """The joints from the root link to ``link``, root first."""
        if link not in self.links:
            raise TaskexpError(f"{self.source}: no link named {link!r}; links: {', '.join(self.links)}")
        path = []
        while link in self._by_child:
            joint = self._by_child[link]
            path.append(joint)
            link = joint.parent
            if len(path) > len(self.joints):
                raise TaskexpError(f"{self.source}: the link tree has a cycle")
        return path[::-1]


def _floats(text: str | None, default: Sequence[float]) -> np.ndarray:
    if text is None:
        return np.asarray(default, dtype=float)
    values = [float(v) for v in text.split()]
    if len(values) != len(default):
        raise TaskexpError(f"expected {len(default)} numbers, got {text!r}")
    return np.asarray(values, dtype=float)


def _optional_float(element: ET.Element | None, key: str) -> float | None:
    value = None if element is None else element.get(key)
    return None if value is None else float(value)


def _attribute(element: ET.Element, key: str, label: str) -> str:
    value = element.get(key)
    if value is None:
        raise TaskexpError(f"{label}: a <{element.tag}> element lacks its {key!r} attribute")
    return value


def parse_urdf(source: str | Path) -> UrdfModel:
    """Read a URDF from a file path or from XML text.

    Only the kinematic content is read: link names and, per joint, type, parent, child,
    origin, axis and limits. Geometry, inertia and transmissions are ignored.
    """
    text, label = _urdf_text(source)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise TaskexpError(f"{label}: not valid URDF XML ({exc})") from None
    if root.tag != "robot":
        raise TaskexpError(f"{label}: the root element is <{root.tag}>, expected <robot>")
    links = tuple(_attribute(link, "name", label) for link in root.findall("link"))
    joints = []
    for element in root.findall("joint"):
        origin, axis, limit = element.find("origin"), element.find("axis"), element.find("limit")
        parent, child = element.find("parent"), element.find("child")
        if parent is None or child is None:
            raise TaskexpError(f"{label}: joint {element.get('name')!r} lacks <parent> or <child>")
        axis_vector = _floats(axis.get("xyz") if axis is not None else None, (1.0, 0.0, 0.0))
        norm = np.linalg.norm(axis_vector)
        joint_type = element.get("type", "")
        if joint_type in MOVABLE_TYPES and norm == 0:
            raise TaskexpError(f"{label}: joint {element.get('name')!r} has a zero axis")
        joints.append(UrdfJoint(
            name=_attribute(element, "name", label),
            type=joint_type,
            parent=_attribute(parent, "link", label),
            child=_attribute(child, "link", label),
            xyz=_floats(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0)),
            rpy=_floats(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0)),
            axis=axis_vector / norm if norm > 0 else axis_vector,
            lower=_optional_float(limit, "lower"),
            upper=_optional_float(limit, "upper"),
            velocity=_optional_float(limit, "velocity"),
            effort=_optional_float(limit, "effort"),
        ))
    return UrdfModel(root.get("name", ""), links, tuple(joints), label)


def _urdf_text(source: str | Path) -> tuple[str, str]:
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return source, "<urdf text>"
    path = Path(source)
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except OSError as exc:
        raise TaskexpError(f"cannot read URDF {path}: {exc.strerror or exc}") from None


# --------------------------------------------------------------------------------------
# Constant transforms
# --------------------------------------------------------------------------------------


def rpy_matrix(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """``Rz(yaw) · Ry(pitch) · Rx(roll)``, the URDF origin rotation."""
    roll, pitch, yaw = rpy
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, translation
    return transform


def _origin(joint: UrdfJoint) -> np.ndarray:
    return _homogeneous(rpy_matrix(joint.rpy), joint.xyz)


# --------------------------------------------------------------------------------------
# Kinematic chain
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KinematicChain:
    """The actuated revolute joints from a URDF root to an end-effector link, as constants.

    Joint ``i`` sits at ``T_{i-1} · offsets[i]`` (``T_{-1}`` the root frame, ``T_i`` the
    frame after joint ``i`` rotated by ``q_i`` about ``axes[i]``); the end-effector frame is
    ``T_{n-1} · ee_offset``.

    :param joints: the actuated joints, root first.
    :param offsets: ``(n, 4, 4)`` constant transforms before each joint (fixed joints and
        held prismatic joints folded in).
    :param axes: ``(n, 3)`` unit joint axes in the joint frames.
    :param ee_offset: ``(4, 4)`` constant transform from the last joint to the end-effector.
    :param root_link: the URDF root link (the frame of every result).
    :param ee_link: the end-effector link.
    """

    joints: tuple[UrdfJoint, ...]
    offsets: np.ndarray
    axes: np.ndarray
    ee_offset: np.ndarray
    root_link: str
    ee_link: str

    @classmethod
    def from_model(cls, model: UrdfModel, ee_link: str,
                   fixed_positions: Mapping[str, float] | None = None) -> KinematicChain:
        """Build the chain root → ``ee_link``.

        :param fixed_positions: displacement at which to hold prismatic joints of the path
            (default 0); naming a joint that is not a prismatic joint of the path is an error.
        """
        fixed_positions = dict(fixed_positions or {})
        path = model.path_to(ee_link)
        actuated, offsets, axes = [], [], []
        pending = np.eye(4)
        for joint in path:
            if joint.type in ACTUATED_TYPES:
                actuated.append(joint)
                offsets.append(pending @ _origin(joint))
                axes.append(joint.axis)
                pending = np.eye(4)
            elif joint.type == "prismatic":
                shift = _homogeneous(np.eye(3), joint.axis * float(fixed_positions.pop(joint.name, 0.0)))
                pending = pending @ _origin(joint) @ shift
            elif joint.type == "fixed":
                pending = pending @ _origin(joint)
            else:
                raise TaskexpError(f"{model.source}: joint {joint.name!r} of type {joint.type!r} is not supported "
                                   "on a kinematic chain (revolute, continuous, prismatic held fixed, fixed)")
        if fixed_positions:
            raise TaskexpError(f"{model.source}: fixed_positions names no prismatic joint of the chain: "
                               f"{', '.join(fixed_positions)}")
        if not actuated:
            raise TaskexpError(f"{model.source}: no revolute joint between {model.root_link!r} and {ee_link!r}")
        return cls(tuple(actuated), np.stack(offsets), np.stack(axes), pending, model.root_link, ee_link)

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [joint.name for joint in self.joints]


class _Constants:
    """The chain's constants as arrays of one namespace/dtype/device (cached per kind).

    With the offset rotation ``O_i`` folded into Rodrigues' formula, joint ``i`` turns the
    running rotation by ``O_i Rot(a_i, q_i) = O_i a aᵀ + cos q · O_i (I − a aᵀ) + sin q · O_i [a]×``.
    """

    def __init__(self, chain: KinematicChain, convert):
        offsets, axes = chain.offsets, chain.axes
        rotations = offsets[:, :3, :3]
        skew = np.zeros((chain.n, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        skew -= skew.transpose(0, 2, 1)
        outer = axes[:, :, None] * axes[:, None, :]
        self.offset_translations = convert(offsets[:, :3, 3])
        self.world_axes_local = convert(rotations @ axes[:, :, None])[..., 0]  # O_i a_i
        self.turn_constant = convert(rotations @ outer)
        self.turn_cos = convert(rotations @ (np.eye(3) - outer))
        self.turn_sin = convert(rotations @ skew)
        self.ee_rotation = convert(chain.ee_offset[:3, :3])
        self.ee_translation = convert(chain.ee_offset[:3, 3])
        self.identity = convert(np.eye(3))


def _cross(a, b):
    """Cross product over the last axis for NumPy arrays and torch tensors alike."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    stack = array_namespace(a).stack
    return stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


@dataclass
class ChainFrames:
    """Joint origins and world axes along a batch of configurations (root frame).

    :param joint_positions: ``(..., n, 3)`` origin of every actuated joint.
    :param joint_axes: ``(..., n, 3)`` unit axis of every actuated joint.
    :param ee_position: ``(..., 3)`` end-effector position.
    :param ee_rotation: ``(..., 3, 3)`` end-effector orientation.
    """

    joint_positions: Any
    joint_axes: Any
    ee_position: Any
    ee_rotation: Any


class BatchedChainKinematics:
    """Forward kinematics and positional Jacobian of a :class:`KinematicChain`."""

    def __init__(self, chain: KinematicChain):
        self.chain = chain
        self._numpy = _Constants(chain, lambda a: np.asarray(a, dtype=float))
        self._torch: dict[tuple, _Constants] = {}

    def _constants(self, q) -> _Constants:
        if not is_torch(q):
            return self._numpy
        import torch

        key = (q.dtype, q.device)
        if key not in self._torch:
            self._torch[key] = _Constants(self.chain, lambda a: torch.as_tensor(a, dtype=q.dtype, device=q.device))
        return self._torch[key]

    def _checked(self, q):
        """``q`` as a float array (or the tensor itself), with ``n`` entries on the last axis."""
        if not is_torch(q):
            q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.chain.n:
            raise TaskexpError(f"expected joint configurations with {self.chain.n} entries, got shape {tuple(q.shape)}")
        return q

    def frames(self, q) -> ChainFrames:
        """Propagate the chain for configurations ``q`` of shape ``(..., n)``."""
        q = self._checked(q)
        xp = array_namespace(q)
        c = self._constants(q)
        # Every joint's turn O_i Rot(a_i, q_i) at once: (..., n, 3, 3).
        turns = c.turn_constant + xp.cos(q)[..., None, None] * c.turn_cos + xp.sin(q)[..., None, None] * c.turn_sin
        # Running rotations R_i = turn_0 ⋯ turn_i (the loop runs over joints, not configurations).
        running = [turns[..., 0, :, :]]
        for i in range(1, self.chain.n):
            running.append(running[-1] @ turns[..., i, :, :])
        identity = np.broadcast_to(c.identity, running[0].shape) if xp is np else c.identity.expand(*running[0].shape)
        before = xp.stack([identity, *running[:-1]], -3)  # rotation in front of joint i's offset
        # p_i = Σ_{k ≤ i} R_{k-1} t_k and z_i = R_{i-1} O_i a_i.
        steps = (before @ c.offset_translations[..., None])[..., 0]
        joint_positions = xp.cumsum(steps, -2)
        joint_axes = (before @ c.world_axes_local[..., None])[..., 0]
        ee_position = joint_positions[..., -1, :] + running[-1] @ c.ee_translation
        return ChainFrames(joint_positions, joint_axes, ee_position, running[-1] @ c.ee_rotation)

    def fk(self, q):
        """End-effector position, shape ``(..., 3)``: ``p = Σ_k R_{k-1} t_k + R_{n-1} t_ee``.

        The same sums in the same order as :meth:`frames` (so the same numbers), without the
        joint axes and the stacked intermediate frames, which the end-effector does not need
        (about 30 % faster for the few configurations of a vectorised environment step).
        """
        q = self._checked(q)
        xp = array_namespace(q)
        c = self._constants(q)
        turns = c.turn_constant + xp.cos(q)[..., None, None] * c.turn_cos + xp.sin(q)[..., None, None] * c.turn_sin
        position = c.offset_translations[0] + 0.0 * q[..., :1]  # broadcast to the batch shape
        running = turns[..., 0, :, :]
        for i in range(1, self.chain.n):
            position = position + running @ c.offset_translations[i]
            running = running @ turns[..., i, :, :]
        return position + running @ c.ee_translation

    def jacobian(self, q):
        """Positional Jacobian ``∂p_ee/∂q``, shape ``(..., 3, n)``: columns ``z_i × (p_ee − p_i)``."""
        return self.fk_and_jacobian(q)[1]

    def fk_and_jacobian(self, q):
        """``(fk(q), jacobian(q))`` from one pass along the chain."""
        frames = self.frames(q)
        columns = _cross(frames.joint_axes, frames.ee_position[..., None, :] - frames.joint_positions)
        jacobian = columns.transpose(-1, -2) if is_torch(columns) else columns.swapaxes(-1, -2)
        return frames.ee_position, jacobian


# --------------------------------------------------------------------------------------
# The robot
# --------------------------------------------------------------------------------------


class UrdfRobot(Robot):
    """A velocity-controlled serial robot read from a URDF (kinematics in the root frame).

    :param urdf: path of the URDF (or its XML text).
    :param ee_link: end-effector link; its frame origin is the task-space point.
    :param name: registry name.
    :param action_limits: joint-velocity limits in rad/s (default: the URDF ``velocity``
        limits, which must then be given and positive for every actuated joint).
    :param joint_limits: position limits (default: the URDF ``lower``/``upper`` limits,
        ``±inf`` for continuous joints).
    :param control_dt: control period Δt in s.
    :param fixed_positions: displacement at which prismatic joints of the chain are held.
    """

    def __init__(self, urdf: str | Path, ee_link: str, name: str | None = None,
                 action_limits: Sequence[float] | None = None, joint_limits: Limits | None = None,
                 control_dt: float = 1 / 25, fixed_positions: Mapping[str, float] | None = None):
        self.urdf = urdf
        self.model = parse_urdf(urdf)
        self.chain = KinematicChain.from_model(self.model, ee_link, fixed_positions)
        self.kinematics = BatchedChainKinematics(self.chain)
        joints = self.chain.joints
        if joint_limits is None:
            joint_limits = Limits(np.array([_lower(j) for j in joints]), np.array([_upper(j) for j in joints]))
        if action_limits is None:
            missing = [j.name for j in joints if not j.velocity or j.velocity <= 0]
            if missing:
                raise TaskexpError(f"{self.model.source}: give action_limits; the URDF has no positive velocity "
                                   f"limit for {', '.join(missing)}")
            action_limits = [float(j.velocity or 0.0) for j in joints]
        limits = np.asarray(action_limits, dtype=float)
        if limits.shape != (self.chain.n,) or np.any(limits <= 0):
            raise TaskexpError(f"action_limits must be {self.chain.n} positive numbers, got {limits.tolist()}")
        if joint_limits.lower.shape != (self.chain.n,) or np.any(joint_limits.lower > joint_limits.upper):
            raise TaskexpError("joint limits must be ordered pairs, one per actuated joint")
        if control_dt <= 0:
            raise TaskexpError(f"control_dt must be positive, got {control_dt:g}")
        super().__init__(name or self.model.name or Path(str(urdf)).stem, joint_limits, limits, control_dt)

    @property
    def n(self) -> int:
        return self.chain.n

    @property
    def m(self) -> int:
        return 3

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in the order of ``q``."""
        return self.chain.joint_names

    @property
    def ee_link(self) -> str:
        return self.chain.ee_link

    @property
    def base_link(self) -> str:
        """The URDF root link, whose frame every position and Jacobian is expressed in."""
        return self.chain.root_link

    def fk(self, q):
        return self.kinematics.fk(q)

    def jacobian(self, q):
        return self.kinematics.jacobian(q)

    def fk_and_jacobian(self, q):
        """End-effector positions and Jacobians from one pass along the chain."""
        return self.kinematics.fk_and_jacobian(q)

    def frames(self, q) -> ChainFrames:
        """Joint origins, joint axes and end-effector pose (e.g. to draw the arm)."""
        return self.kinematics.frames(q)

    def __repr__(self) -> str:
        return f"UrdfRobot({self.name!r}, ee_link={self.ee_link!r}, n={self.n})"


def _lower(joint: UrdfJoint) -> float:
    return -np.inf if joint.type == "continuous" or joint.lower is None else joint.lower


def _upper(joint: UrdfJoint) -> float:
    return np.inf if joint.type == "continuous" or joint.upper is None else joint.upper


# --------------------------------------------------------------------------------------
# Factories
# --------------------------------------------------------------------------------------

TIAGO_EE_LINK = "arm_tool_link"
KUKA_EE_LINK = "lbr_iiwa_link_7"
PANDA_EE_LINK = "panda_grasptarget"

#: KUKA LBR iiwa 14 R820 maximum axis speeds (85, 85, 100, 75, 130, 135, 135 °/s, KUKA
#: product data sheet); pybullet_data's model.urdf gives a placeholder ``velocity="10"``.
KUKA_IIWA_ACTION_LIMITS = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])


def tiago_urdf_path() -> Path:
    """The project's generated TIAGo-like URDF (``taskexp/data/tiago.urdf``)."""
    return Path(__file__).resolve().parent.parent / "data" / "tiago.urdf"


def pybullet_data_urdf(relative: str) -> Path:
    """Locate a URDF shipped in ``pybullet_data`` (the package is only used to find files)."""
    try:
        import pybullet_data
    except ImportError:  # pragma: no cover
        raise TaskexpError("pybullet_data is not installed; cannot locate " + relative) from None
    path = Path(pybullet_data.getDataPath()) / relative
    if not path.is_file():
        raise TaskexpError(f"{relative} is not in pybullet_data ({path})")
    return path


def tiago(control_dt: float = 1 / 25, **kwargs) -> UrdfRobot:
    """The 7-DoF TIAGo-like arm of ``taskexp/data/tiago.urdf`` (thesis Tables A.9, A.11).

    Joint and action limits are the URDF's, which are the thesis' (Table A.9); the
    end-effector is ``arm_tool_link``; positions are in the ``base_footprint`` frame (floor
    level, robot centre). Default Δt = 1/25 s (TIAGo reaching, 25 Hz); the shelf task uses 1/100.
    """
    kwargs.setdefault("name", "tiago")
    return UrdfRobot(tiago_urdf_path(), TIAGO_EE_LINK, control_dt=control_dt, **kwargs)


def kuka_iiwa(control_dt: float = 1 / 25, **kwargs) -> UrdfRobot:
    """pybullet_data's ``kuka_iiwa/model.urdf`` (7 revolute joints, end-effector ``lbr_iiwa_link_7``).

    Action limits: the iiwa 14 R820 data-sheet axis speeds (:data:`KUKA_IIWA_ACTION_LIMITS`).
    """
    kwargs.setdefault("name", "kuka_iiwa")
    kwargs.setdefault("action_limits", KUKA_IIWA_ACTION_LIMITS)
    return UrdfRobot(pybullet_data_urdf("kuka_iiwa/model.urdf"), KUKA_EE_LINK, control_dt=control_dt, **kwargs)


def franka_panda(control_dt: float = 1 / 25, ee_link: str = PANDA_EE_LINK, **kwargs) -> UrdfRobot:
    """pybullet_data's ``franka_panda/panda.urdf``: the 7 arm joints, end-effector
    ``panda_grasptarget`` (10.5 cm beyond the hand flange); the prismatic fingers lie off
    the chain and are ignored. Action limits: the URDF's velocity limits (2.175 / 2.61 rad/s,
    Franka's data sheet)."""
    kwargs.setdefault("name", "franka_panda")
    return UrdfRobot(pybullet_data_urdf("franka_panda/panda.urdf"), ee_link, control_dt=control_dt, **kwargs)


def from_urdf(path: str | Path, ee_link: str, **kwargs) -> UrdfRobot:
    """A user's URDF: the revolute chain from its root link to ``ee_link`` (see :class:`UrdfRobot`)."""
    return UrdfRobot(path, ee_link, **kwargs)
