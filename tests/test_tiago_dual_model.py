"""Robot v1 (the right arm of TIAGo++ on the dual-arm torso) and robot v0's stability.

The forward-kinematics check is independent of our facts file: the joint origins below are
the raw numbers of the public description, with its ``reflect`` / ``tiago_dual`` expressions
evaluated here (reflect = 1 for the right arm, tiago_dual = 1), not read from
``taskexp/data/tiago_dual_right_arm.json``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pybullet as pb
import pytest

import taskexp.robots
from taskexp.envs.tiago.sim import PhysicsSettings, TiagoSim
from taskexp.robots.tiago_model import (
    FIXED_LINKS,
    MODELS,
    SELF_COLLISION_EXCLUDED_PAIRS,
    TIAGO_DUAL_RIGHT,
    TIAGO_V0,
    URDF_PATH,
    generate_urdf,
    tiago_dual_right,
)
from taskexp.robots.urdf import tiago

DEG = math.pi / 180
REFLECT = 1  # tiago_dual.urdf.xacro: tiago_arm name="arm_right" ... reflect="1"
TIAGO_DUAL = 1  # ... tiago_dual="1"

#: Fixed frames from the floor to torso_lift_link (xyz, rpy in rad).
#: base_footprint -> base_link: 0.0985 m (pmb2 base height; not in the mirrored repositories).
#: base_link -> torso_fixed_link: tiago_dual_description/urdf/torso/torso_dual.urdf.xacro,
#:   macro tiago_dual_torso, joint ${name}_fixed_joint.
#: torso_fixed_link -> torso_lift_link: same macro, prismatic ${name}_lift_joint, origin z 0.597,
#:   axis z, plus the lift height held by the model.
BASE_FRAMES = [
    ((0.0, 0.0, 0.0985), (0.0, 0.0, 0.0)),
    ((-0.062, 0.0, 0.193), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.597 + TIAGO_DUAL_RIGHT.torso_lift_height), (0.0, 0.0, 0.0)),
]

#: The seven arm joints (xyz, rpy), all with axis (0, 0, 1), from
#: arm_1: tiago_dual_description/robots/tiago_dual.urdf.xacro, the origin block of the right arm;
#: arm_2..arm_4: tiago_description/urdf/arm/arm.urdf.xacro, macro tiago_arm, ${name}_N_joint;
#: arm_5..arm_7: tiago_description/urdf/arm/wrist.urdf.xacro, macro wrist (wrist-2010).
ARM_JOINTS = [
    ((0.02556, -0.19, -0.171), (0.0, 0.0, -90 * DEG)),
    ((0.125, TIAGO_DUAL * -0.0195, REFLECT * -0.031), (REFLECT * TIAGO_DUAL * -90.0 * DEG, 0.0, 0.0)),
    ((0.0895, 0.0, -0.0015), (-90.0 * DEG, (90.0 - REFLECT * 90.0) * DEG, REFLECT * 90.0 * DEG)),
    ((-0.02, -0.027, REFLECT * -0.222), (REFLECT * -90.0 * DEG, -90.0 * DEG, 0.0 * DEG)),
    ((REFLECT * -0.162, REFLECT * 0.02, REFLECT * 0.027), (90.0 * DEG, -90.0 * DEG, -90.0 * DEG)),
    ((0.0, 0.0, REFLECT * 0.15), (0.0 * DEG, -90.0 * DEG, -90.0 * DEG)),
    ((0.0, 0.0, 0.0), (90.0 * DEG, 0.0 * DEG, 90.0 * DEG)),
]
#: arm.urdf.xacro, macro tiago_arm, ${name}_tool_joint: z = reflect * tool_link_z_offset (0.046, wrist-2010).
TOOL_JOINT = ((0.0, 0.0, REFLECT * 0.046), (90.0 * DEG, REFLECT * -90.0 * DEG, 180 * DEG))

#: Thesis Tables A.9 / A.11.
THESIS_LOWER = [-1.17, -1.17, -0.78, -0.39, -2.09, -1.41, -2.09]
THESIS_UPPER = [1.57, 1.57, 3.92, 2.35, 2.09, 1.41, 2.09]
THESIS_VELOCITY = [0.975, 0.975, 1.175, 1.175, 0.975, 0.88, 0.88]
#: TIAGo++ limits of arm.urdf.xacro (tiago_dual == 1 branches) and wrist.urdf.xacro (wrist-2010 with
#: the F/T sensor: wrist_6_range 81 deg), degrees; velocities arm_N_max_vel / wrist_N_max_vel.
DESCRIPTION_LOWER_DEG = [-67.5, -67.5, -45.0, -22.5, -120.0, -81.0, -120.0]
DESCRIPTION_UPPER_DEG = [90.0, 90.0, 225.0, 135.0, 120.0, 81.0, 120.0]
DESCRIPTION_VELOCITY = [1.95, 1.95, 2.35, 2.35, 1.95, 1.76, 1.76]


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF origin rotation Rz(yaw) Ry(pitch) Rx(roll), written out here."""
    cx, sx, cy, sy, cz, sz = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _frame(xyz, rpy) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = _rotation(*rpy)
    transform[:3, 3] = xyz
    return transform


def reference_fk(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool-frame positions (k, 3) and rotations (k, 3, 3) from the description's raw numbers."""
    q = np.atleast_2d(q)
    base = np.eye(4)
    for xyz, rpy in BASE_FRAMES:
        base = base @ _frame(xyz, rpy)
    transforms = np.repeat(base[None], len(q), axis=0)
    for i, (xyz, rpy) in enumerate(ARM_JOINTS):
        c, s = np.cos(q[:, i]), np.sin(q[:, i])
        about_z = np.zeros((len(q), 4, 4))
        about_z[:, 0, 0], about_z[:, 0, 1], about_z[:, 1, 0], about_z[:, 1, 1] = c, -s, s, c
        about_z[:, 2, 2] = about_z[:, 3, 3] = 1.0
        transforms = transforms @ _frame(xyz, rpy) @ about_z
    transforms = transforms @ _frame(*TOOL_JOINT)
    return transforms[:, :3, 3], transforms[:, :3, :3]


def _random_configurations(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(THESIS_LOWER, THESIS_UPPER, size=(count, 7))


@pytest.fixture(scope="module")
def bullet():
    """The v1 URDF in a PyBullet DIRECT client: (client, body, link index by name, arm joint indices)."""
    client = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(TIAGO_DUAL_RIGHT.urdf_path), useFixedBase=True, flags=pb.URDF_USE_SELF_COLLISION,
                       physicsClientId=client)
    links, joints, parents = {"base_footprint": -1}, {}, {}
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        info = pb.getJointInfo(body, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
        parents[j] = info[16]
    arm = [joints[f"arm_{i}_joint"] for i in range(1, 8)]
    yield client, body, links, arm, parents
    pb.disconnect(physicsClientId=client)


def _set(bullet, q) -> None:
    client, body, _, arm, _ = bullet
    for joint, angle in zip(arm, q, strict=True):
        pb.resetJointState(body, joint, float(angle), 0.0, physicsClientId=client)


# ---- (a) forward kinematics against the public description -----------------------------


def test_fk_matches_description_urdf_robot():
    q = _random_configurations(1000, seed=11)
    expected, _ = reference_fk(q)
    error = np.linalg.norm(tiago_dual_right().fk(q) - expected, axis=-1)
    assert error.max() <= 1e-6, error.max()


def test_fk_matches_description_pybullet(bullet):
    client, body, links, _, _ = bullet
    q = _random_configurations(1000, seed=12)
    expected, rotations = reference_fk(q)
    worst_position = worst_rotation = 0.0
    for k, angles in enumerate(q):
        _set(bullet, angles)
        state = pb.getLinkState(body, links["arm_tool_link"], computeForwardKinematics=True, physicsClientId=client)
        worst_position = max(worst_position, float(np.linalg.norm(np.array(state[4]) - expected[k])))
        rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        worst_rotation = max(worst_rotation, float(np.abs(rotation - rotations[k]).max()))
    assert worst_position <= 1e-6, worst_position
    assert worst_rotation <= 1e-6, worst_rotation


def test_shoulder_sits_on_the_right_side_of_the_dual_torso(bullet):
    client, body, links, _, _ = bullet
    _set(bullet, np.zeros(7))
    shoulder = np.array(pb.getLinkState(body, links["arm_1_link"], physicsClientId=client)[4])
    base = np.eye(4)
    for xyz, rpy in [*BASE_FRAMES, ARM_JOINTS[0]]:
        base = base @ _frame(xyz, rpy)
    np.testing.assert_allclose(shoulder, base[:3, 3], atol=1e-6)
    np.testing.assert_allclose(shoulder, [-0.03644, -0.19, 0.7175 + TIAGO_DUAL_RIGHT.torso_lift_height], atol=1e-6)


# ---- (b) robot v0 is unchanged -------------------------------------------------------------


def test_v0_urdf_is_unchanged():
    committed = URDF_PATH.read_text(encoding="utf-8")
    assert generate_urdf() == committed
    assert generate_urdf(model=TIAGO_V0) == committed
    assert TIAGO_V0.urdf_path == URDF_PATH
    assert TIAGO_V0.fixed_links == FIXED_LINKS
    assert TIAGO_V0.self_collision_excluded_pairs == SELF_COLLISION_EXCLUDED_PAIRS


def test_v1_urdf_is_current():
    assert TIAGO_DUAL_RIGHT.urdf_path.read_text(encoding="utf-8") == generate_urdf(model=TIAGO_DUAL_RIGHT), \
        "taskexp/data/tiago_dual_right.urdf is stale: run `python -m taskexp.robots.tiago_model`"


def test_models_and_registry():
    assert MODELS == {"tiago": TIAGO_V0, "tiago-dual-right": TIAGO_DUAL_RIGHT}
    assert (TIAGO_V0.version, TIAGO_DUAL_RIGHT.version) == (0, 1)
    robot = taskexp.robots.load("tiago-dual-right")
    assert robot.name == "tiago-dual-right"
    assert robot.joint_names == tiago().joint_names  # our names, identical to v0's
    assert robot.ee_link == TIAGO_DUAL_RIGHT.ee_link == "arm_tool_link"


# ---- (c) joint limits --------------------------------------------------------------------


def test_v1_limits_are_the_thesis_and_within_the_description():
    robot = tiago_dual_right()
    np.testing.assert_array_equal(robot.joint_limits.lower, THESIS_LOWER)
    np.testing.assert_array_equal(robot.joint_limits.upper, THESIS_UPPER)
    np.testing.assert_array_equal(robot.action_limits, THESIS_VELOCITY)
    v0 = tiago()
    np.testing.assert_array_equal(robot.joint_limits.lower, v0.joint_limits.lower)
    np.testing.assert_array_equal(robot.joint_limits.upper, v0.joint_limits.upper)
    # The thesis' numbers are the TIAGo++ description's, rounded inwards to 0.01 rad; the action
    # limits are half the description's velocity limits.
    lower, upper = np.deg2rad(DESCRIPTION_LOWER_DEG), np.deg2rad(DESCRIPTION_UPPER_DEG)
    assert np.all(lower <= robot.joint_limits.lower) and np.all(robot.joint_limits.lower - lower < 0.01)
    assert np.all(robot.joint_limits.upper <= upper) and np.all(upper - robot.joint_limits.upper < 0.01)
    np.testing.assert_allclose(robot.action_limits, np.array(DESCRIPTION_VELOCITY) / 2)


# ---- (d) collision pairs ------------------------------------------------------------------


def _candidate_pairs(bullet) -> list[tuple[str, str]]:
    """Link pairs PyBullet checks (not parent–child) that are not both fixed."""
    _, _, links, _, parents = bullet
    names = [name for name in links if name not in ("base_footprint", TIAGO_DUAL_RIGHT.ee_link)]
    pairs = []
    for a, b in itertools.combinations(names, 2):
        if a in TIAGO_DUAL_RIGHT.fixed_links and b in TIAGO_DUAL_RIGHT.fixed_links:
            continue
        if parents[links[a]] == links[b] or parents[links[b]] == links[a]:
            continue
        pairs.append((a, b))
    return pairs


def _distance(bullet, a: str, b: str) -> float:
    client, body, links, _, _ = bullet
    points = pb.getClosestPoints(body, body, 0.5, links[a], links[b], physicsClientId=client)
    return min((p[8] for p in points), default=0.5)


def _excluded() -> set[frozenset[str]]:
    return {frozenset(pair) for pair in TIAGO_DUAL_RIGHT.self_collision_excluded_pairs}


@pytest.mark.parametrize("which", ["zero", "mid"])
def test_no_contact_outside_exclusions(bullet, which):
    q = np.zeros(7) if which == "zero" else (np.array(THESIS_LOWER) + THESIS_UPPER) / 2
    _set(bullet, q)
    touching = [pair for pair in _candidate_pairs(bullet)
                if frozenset(pair) not in _excluded() and _distance(bullet, *pair) <= 0.0]
    assert touching == []


def test_excluded_pairs_are_exactly_the_always_overlapping(bullet):
    pairs = _candidate_pairs(bullet)
    always = set(map(frozenset, pairs))
    for q in _random_configurations(300, seed=13):
        _set(bullet, q)
        always = {pair for pair in always if _distance(bullet, *sorted(pair)) < 0.0}
    assert always == _excluded()


def test_sim_uses_the_model():
    robot = tiago_dual_right()
    sim = TiagoSim(robot, 25.0, PhysicsSettings(25.0), model=TIAGO_DUAL_RIGHT)
    try:
        assert sim.model is TIAGO_DUAL_RIGHT
        assert sim.configuration_is_free(np.zeros(7))
        q = sim.sample_free_configuration(np.random.default_rng(0), 0.8)
        np.testing.assert_allclose(sim.ee_position(), robot.fk(q), atol=1e-6)
    finally:
        sim.close()
