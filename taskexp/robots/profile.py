"""Robot profiles: what the simulator layer needs to know about a serial arm (issue 20, docs/arms.md).

An :class:`ArmProfile` (defined in :mod:`taskexp.robots.arm`, below the TIAGo models; importable from here)
replaces every TIAGo constant of the simulators
(:class:`~taskexp.envs.tiago.sim.TiagoSim`, :class:`~taskexp.envs.tiago.mujoco_sim.MujocoTiagoSim`): the
URDF, the end-effector link, the controlled chain (the revolute joints root → end-effector, read by
:class:`~taskexp.robots.urdf.UrdfRobot`), the links that never move (no collisions among them, with the floor
or static obstacles), the self-collision exclusions besides PyBullet's parent–child rule, the motor force,
and optionally the action limits (URDF velocity limits otherwise), the goal ball and the camera.

* The TIAGo models provide theirs (:meth:`taskexp.robots.tiago_model.TiagoModel.profile`), with the
  committed exclusions and the thesis' goal ball: the TIAGo tasks behave exactly as before.
* Any other arm (:func:`arm_profile`: ``panda``, ``kuka-iiwa``, ``tiago`` or a path to a ``.urdf``) gets a
  profile derived from its URDF: fixed links = the root and every link welded to it by fixed joints;
  exclusions = the non-adjacent link pairs whose collision shapes overlap in every one of
  :data:`OVERLAP_SAMPLES` random configurations (measured in PyBullet when the simulator is built,
  :func:`taskexp.envs.tiago.sim.always_overlapping_pairs`, as tiago_model's were).

Bad input (:func:`check_urdf_arm`) is one line naming the file and the problem.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.robots.arm import DEFAULT_MOTOR_FORCE, ArmProfile, file_sha256
from taskexp.robots.tiago_model import TIAGO_DUAL_RIGHT
from taskexp.robots.urdf import (
    ACTUATED_TYPES,
    KUKA_EE_LINK,
    KUKA_IIWA_ACTION_LIMITS,
    PANDA_EE_LINK,
    UrdfRobot,
    parse_urdf,
    pybullet_data_urdf,
)

#: Random configurations over the full joint ranges in which a link pair must overlap to be excluded.
OVERLAP_SAMPLES = 500

#: Named arms of ``--robot`` (``tiago`` is robot v1, the TIAGo++ right arm; ``tiago-dual-right`` its alias).
ARM_NAMES = ("panda", "kuka-iiwa", "tiago")
ARM_ALIASES = {"tiago-dual-right": "tiago"}

__all__ = ["ARM_ALIASES", "ARM_NAMES", "DEFAULT_MOTOR_FORCE", "OVERLAP_SAMPLES", "ArmProfile", "arm_profile",
           "canonical_robot", "check_urdf_arm", "default_ee_link", "file_sha256", "is_urdf_path", "welded_links"]


def is_urdf_path(robot: str) -> bool:
    return robot.endswith(".urdf")


def canonical_robot(robot: str) -> str:
    """``robot`` as a run stores it: a named arm's canonical name, or the URDF's absolute path; a
    one-line error for unknown names and missing files."""
    if is_urdf_path(robot):
        path = Path(robot).expanduser().resolve()
        if not path.is_file():
            raise TaskexpError(f"{robot}: no such URDF file")
        return str(path)
    robot = ARM_ALIASES.get(robot, robot)
    if robot not in ARM_NAMES:
        raise TaskexpError(f"unknown robot {robot!r}; name one of {', '.join(ARM_NAMES)} or a path to a .urdf file")
    return robot


def default_ee_link(model) -> str:
    """The end-effector of an unambiguous chain: the one leaf link with the most revolute joints on its
    path from the root and no prismatic joint there (a gripper's fingers are not the chain's end)."""
    parents = {joint.parent for joint in model.joints}
    scores = {}
    for link in model.links:
        if link in parents:
            continue
        path = model.path_to(link)
        if any(joint.type == "prismatic" for joint in path):
            continue
        scores[link] = sum(joint.type in ACTUATED_TYPES for joint in path)
    best = max(scores.values(), default=0)
    if best == 0:
        raise TaskexpError(f"{model.source}: no revolute chain from the root link {model.root_link!r} to a leaf link")
    leaves = [link for link, score in scores.items() if score == best]
    if len(leaves) > 1:
        raise TaskexpError(f"{model.source}: the end-effector is ambiguous (leaf links {', '.join(leaves)}); "
                           "name one with --ee-link")
    return leaves[0]


def check_urdf_arm(path: str | Path, ee_link: str | None = None):
    """Parse a user's URDF and check that it is an arm the reaching task can run: a revolute chain from the
    root to ``ee_link`` (default :func:`default_ee_link`) whose every joint has finite, ordered position
    limits and a positive velocity limit. Returns the :class:`~taskexp.robots.urdf.UrdfRobot`; one-line
    :class:`TaskexpError` naming the file otherwise."""
    try:
        model = parse_urdf(Path(path))
    except (ValueError, TypeError) as exc:  # a malformed number (float('x'))
        raise TaskexpError(f"{path}: not a valid URDF ({exc})") from None
    model.root_link  # noqa: B018 (one root, or a one-line error)
    link = default_ee_link(model) if ee_link is None else ee_link
    if link not in model.links:
        raise TaskexpError(f"{path}: no link named {link!r} (--ee-link); links: {', '.join(model.links)}")
    chain = _chain(model, link)
    missing = [j.name for j in chain if not j.velocity or j.velocity <= 0]
    if missing:
        raise TaskexpError(f"{path}: joints without a positive velocity limit: {', '.join(missing)}")
    unlimited = [j.name for j in chain if j.type == "continuous" or j.lower is None or j.upper is None
                 or not (np.isfinite(j.lower) and np.isfinite(j.upper) and j.lower < j.upper)]
    if unlimited:
        raise TaskexpError(f"{path}: joints without finite position limits (lower < upper): {', '.join(unlimited)}")
    return UrdfRobot(Path(path), link, name=str(path))


def _chain(model, ee_link: str):
    chain = [joint for joint in model.path_to(ee_link) if joint.type in ACTUATED_TYPES]
    if not chain:
        raise TaskexpError(f"{model.source}: no revolute joint between {model.root_link!r} and {ee_link!r}")
    return chain


def welded_links(model) -> tuple[str, ...]:
    """The root link and every link joined to it through fixed joints only (they never move)."""
    fixed = [model.root_link]
    changed = True
    while changed:
        changed = False
        for joint in model.joints:
            if joint.type == "fixed" and joint.parent in fixed and joint.child not in fixed:
                fixed.append(joint.child)
                changed = True
    return tuple(fixed)


def arm_profile(robot: str, ee_link: str | None = None) -> ArmProfile:
    """The profile of ``--robot robot`` (a named arm or a URDF path) with end-effector ``ee_link``
    (default: the arm's own, or :func:`default_ee_link` of a URDF)."""
    robot = canonical_robot(robot)
    if robot == "tiago":
        if ee_link not in (None, TIAGO_DUAL_RIGHT.ee_link):
            profile = replace(TIAGO_DUAL_RIGHT.profile, ee_link=ee_link, registry_name=None, goal_ball=None)
            check_urdf_arm(profile.urdf_path, ee_link)
            return profile
        return TIAGO_DUAL_RIGHT.profile
    if robot == "panda":
        path, default_link, limits = pybullet_data_urdf("franka_panda/panda.urdf"), PANDA_EE_LINK, None
    elif robot == "kuka-iiwa":
        path, default_link = pybullet_data_urdf("kuka_iiwa/model.urdf"), KUKA_EE_LINK
        limits = tuple(float(v) for v in KUKA_IIWA_ACTION_LIMITS)
    else:
        path, default_link, limits = Path(robot), None, None
    link = ee_link or default_link
    if limits is None:
        link = check_urdf_arm(path, link).ee_link
    elif link not in parse_urdf(path).links:
        raise TaskexpError(f"{path}: no link named {link!r} (--ee-link)")
    return ArmProfile(name=robot, urdf_path=Path(path), ee_link=link, fixed_links=welded_links(parse_urdf(path)),
                      action_limits=limits, sha256=file_sha256(path))
