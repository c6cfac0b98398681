"""The arm profile: what the simulator layer needs to know about a serial arm (:class:`ArmProfile`, issue 20).

Below both sources of profiles, so that the dependencies run one way (``urdf`` ← ``arm`` ← ``tiago_model`` ←
``profile``): the TIAGo models provide theirs (:meth:`taskexp.robots.tiago_model.TiagoModel.profile`), and
:func:`taskexp.robots.profile.arm_profile` derives one from any URDF (docs/arms.md). Both names are importable
from :mod:`taskexp.robots.profile` as well.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path

from taskexp.robots import load
from taskexp.robots.urdf import UrdfRobot

#: Maximum force (N·m) of every arm joint's velocity motor in a derived profile: TIAGo's stiff servo
#: (:data:`taskexp.robots.tiago_model.ARM_JOINT_EFFORT`), not the URDF effort (docs/arms.md).
DEFAULT_MOTOR_FORCE = 500.0


@dataclass(frozen=True)
class ArmProfile:
    """A velocity-controlled serial arm as the simulators see it.

    :param name: the arm's name (``--robot`` value, or the URDF path).
    :param urdf_path: the URDF file.
    :param ee_link: the end-effector link (its origin is the task-space point).
    :param fixed_links: links that never move (the root first).
    :param self_collision_excluded_pairs: non-adjacent link pairs never checked against each other
        (``None``: measured by sampling when a simulator is first built).
    :param motor_force: maximum force of every arm joint's velocity motor, N·m.
    :param action_limits: joint-velocity limits, rad/s (``None``: the URDF's ``velocity`` limits).
    :param registry_name: build the kinematic model with :func:`taskexp.robots.load` of this name (the
        TIAGo models: exactly the robots of the TIAGo tasks); ``None``: :class:`UrdfRobot` of the file.
    :param goal_ball: ``(centre, radius)`` of the goal region (``None``: derived from the workspace,
        :func:`taskexp.envs.tiago.arm.derived_goal_ball`).
    :param sha256: SHA-256 of the URDF file's bytes.
    """

    name: str
    urdf_path: Path
    ee_link: str
    fixed_links: tuple[str, ...]
    self_collision_excluded_pairs: tuple[tuple[str, str], ...] | None = None
    motor_force: float = DEFAULT_MOTOR_FORCE
    action_limits: tuple[float, ...] | None = None
    registry_name: str | None = None
    goal_ball: tuple[tuple[float, float, float], float] | None = None
    sha256: str = field(default="", compare=False)

    def robot(self, control_dt: float = 1 / 25):
        """The kinematic model (:class:`~taskexp.robots.urdf.UrdfRobot`) with control period ``control_dt``."""
        if self.registry_name is not None:
            robot = load(self.registry_name, control_dt=control_dt)
            assert isinstance(robot, UrdfRobot)
            return robot
        return UrdfRobot(self.urdf_path, self.ee_link, name=self.name, action_limits=self.action_limits,
                         control_dt=control_dt)

    def with_exclusions(self, pairs: tuple[tuple[str, str], ...]) -> ArmProfile:
        return replace(self, self_collision_excluded_pairs=pairs)

    @property
    def has_meshes(self) -> bool:
        return "<mesh" in self.urdf_path.read_text(encoding="utf-8")


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
