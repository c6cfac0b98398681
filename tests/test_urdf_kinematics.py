"""Batched URDF kinematics (issue 4): PyBullet agreement for all three URDFs, batching, torch,
the URDF parser, the registry, and the generated TIAGo-like model."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from taskexp.errors import TaskexpError
from taskexp.robots import load, names
from taskexp.robots.tiago_model import URDF_PATH, generate_urdf
from taskexp.robots.urdf import (
    KUKA_IIWA_ACTION_LIMITS,
    UrdfRobot,
    franka_panda,
    from_urdf,
    kuka_iiwa,
    parse_urdf,
    rpy_matrix,
    tiago,
)

FACTORIES = {"tiago": tiago, "kuka_iiwa": kuka_iiwa, "franka_panda": franka_panda}

# Thesis Table A.9 (and A.11), typed in here rather than read from the data file.
THESIS_LOWER = [-1.17, -1.17, -0.78, -0.39, -2.09, -1.41, -2.09]
THESIS_UPPER = [1.57, 1.57, 3.92, 2.35, 2.09, 1.41, 2.09]
THESIS_ACTION_LIMITS = [0.975, 0.975, 1.175, 1.175, 0.975, 0.88, 0.88]


class PyBulletReference:
    """A robot's URDF loaded in a PyBullet DIRECT client (the reference kinematics)."""

    def __init__(self, robot: UrdfRobot):
        self.client = pb.connect(pb.DIRECT)
        self.body = pb.loadURDF(str(robot.urdf), useFixedBase=True, physicsClientId=self.client)
        infos = [pb.getJointInfo(self.body, j, physicsClientId=self.client)
                 for j in range(pb.getNumJoints(self.body, physicsClientId=self.client))]
        by_name = {info[1].decode(): info[0] for info in infos}
        self.arm = [by_name[name] for name in robot.joint_names]
        self.movable = [info[0] for info in infos if info[2] != pb.JOINT_FIXED]
        self.ee = next(info[0] for info in infos if info[12].decode() == robot.ee_link)

    def set(self, q: np.ndarray, others: np.ndarray) -> list[float]:
        """Set the chain to ``q`` and every other movable joint (e.g. fingers) to ``others``."""
        values = dict(zip(self.movable, others, strict=True))
        values.update(zip(self.arm, q, strict=True))
        for joint, value in values.items():
            pb.resetJointState(self.body, joint, float(value), physicsClientId=self.client)
        return [values[j] for j in self.movable]

    def fk_and_jacobian(self, q: np.ndarray, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        positions = self.set(q, others)
        state = pb.getLinkState(self.body, self.ee, computeForwardKinematics=True, physicsClientId=self.client)
        zeros = [0.0] * len(self.movable)
        # localPosition is relative to the link frame (checked: the COM offset is not involved).
        linear, _ = pb.calculateJacobian(self.body, self.ee, [0.0, 0.0, 0.0], positions, zeros, zeros,
                                         physicsClientId=self.client)
        columns = [self.movable.index(j) for j in self.arm]
        return np.asarray(state[4]), np.asarray(linear)[:, columns]

    def close(self) -> None:
        pb.disconnect(physicsClientId=self.client)


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_fk_and_jacobian_agree_with_pybullet(name):
    robot = FACTORIES[name]()
    reference = PyBulletReference(robot)
    rng = np.random.default_rng(7)
    configs = robot.sample_configurations(rng, 30)
    others = rng.uniform(0.0, 0.04, (30, len(reference.movable)))  # Panda fingers move; they must not matter
    positions, jacobians = robot.fk(configs), robot.jacobian(configs)  # one batched call each
    try:
        for q, other, x, jac in zip(configs, others, positions, jacobians, strict=True):
            x_ref, jac_ref = reference.fk_and_jacobian(q, other)
            np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-6)
            np.testing.assert_allclose(jac, jac_ref, rtol=0, atol=1e-6)
    finally:
        reference.close()


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_chain_has_seven_revolute_joints_to_the_named_end_effector(name):
    robot = FACTORIES[name]()
    assert (robot.n, robot.m) == (7, 3)
    assert len(set(robot.joint_names)) == 7
    assert robot.base_link == parse_urdf(robot.urdf).root_link
    assert all(robot.model.joint(j).type in ("revolute", "continuous") for j in robot.joint_names)


def test_jacobian_matches_central_differences():
    robot = tiago()
    q = robot.sample_configurations(np.random.default_rng(3), 5)
    h = 1e-6
    numeric = np.stack([(robot.fk(q + h * e) - robot.fk(q - h * e)) / (2 * h) for e in np.eye(7)], -1)
    np.testing.assert_allclose(robot.jacobian(q), numeric, atol=1e-8)


def test_leading_batch_axes_are_kept_and_match_single_calls():
    robot = kuka_iiwa()
    q = robot.sample_configurations(np.random.default_rng(4), 6).reshape(2, 3, 7)
    x, jac = robot.fk(q), robot.jacobian(q)
    assert x.shape == (2, 3, 3) and jac.shape == (2, 3, 3, 7)
    np.testing.assert_allclose(x[1, 2], robot.fk(q[1, 2]), atol=1e-14)
    np.testing.assert_allclose(jac[0, 1], robot.jacobian(q[0, 1]), atol=1e-14)
    x_again, jac_again = robot.fk_and_jacobian(q)
    np.testing.assert_array_equal(x_again, x)
    np.testing.assert_array_equal(jac_again, jac)
    with pytest.raises(TaskexpError, match="7 entries"):
        robot.fk(np.zeros(6))


def test_torch_variant_matches_numpy_and_autograd():
    torch = pytest.importorskip("torch")
    robot = franka_panda()
    q = robot.sample_configurations(np.random.default_rng(5), 4)
    q_torch = torch.tensor(q, dtype=torch.float64)
    x, jac = robot.fk(q_torch), robot.jacobian(q_torch)
    assert isinstance(x, torch.Tensor) and x.dtype == torch.float64
    np.testing.assert_allclose(x.numpy(), robot.fk(q), atol=1e-12)
    np.testing.assert_allclose(jac.numpy(), robot.jacobian(q), atol=1e-12)
    autograd = torch.autograd.functional.jacobian(robot.fk, q_torch[0])
    np.testing.assert_allclose(autograd.numpy(), robot.jacobian(q[0]), atol=1e-12)
    assert robot.fk(torch.zeros(7, dtype=torch.float32)).dtype == torch.float32


def test_rpy_matrix_is_the_urdf_fixed_axis_convention():
    roll, pitch, yaw = 0.3, -0.7, 1.1
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_matrix((roll, pitch, yaw)), rz @ ry @ rx, atol=1e-15)


TOY_URDF = """<robot name="toy">
  <link name="base"/><link name="a"/><link name="slide"/><link name="b"/><link name="tip"/><link name="side"/>
  <joint name="j1" type="continuous"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/></joint>
  <joint name="lift" type="prismatic"><parent link="a"/><child link="slide"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="slide"/><child link="b"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="2"/></joint>
  <joint name="tool" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>
  <joint name="branch" type="revolute"><parent link="a"/><child link="side"/>
    <origin xyz="0 1 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1"/></joint>
</robot>"""


def test_parser_folds_fixed_and_held_prismatic_joints_and_ignores_branches(tmp_path):
    path = tmp_path / "toy.urdf"
    path.write_text(TOY_URDF)
    robot = from_urdf(path, "tip", action_limits=[1.0, 2.0], fixed_positions={"lift": 0.25})
    assert robot.joint_names == ["j1", "j2"]
    assert robot.joint_limits.lower[0] == -np.inf and robot.joint_limits.upper[1] == 1.0
    q = np.array([0.4, -0.3])
    expected = np.array([np.cos(0.4) + 0.5 * np.cos(0.1), np.sin(0.4) + 0.5 * np.sin(0.1), 0.75])
    np.testing.assert_allclose(robot.fk(q), expected, atol=1e-12)
    # the same through the registry, by path
    loaded = load(str(path), ee_link="tip", action_limits=[1, 2], fixed_positions={"lift": 0.25})
    np.testing.assert_allclose(loaded.fk(q), expected, atol=1e-12)


def test_parser_and_registry_errors_are_one_line_taskexp_errors(tmp_path):
    path = tmp_path / "toy.urdf"
    path.write_text(TOY_URDF)
    with pytest.raises(TaskexpError, match="no link named 'hand'"):
        from_urdf(path, "hand")
    with pytest.raises(TaskexpError, match="give action_limits"):
        from_urdf(path, "tip")  # the continuous joint has no velocity limit
    with pytest.raises(TaskexpError, match="ee_link"):
        load(str(path))
    with pytest.raises(TaskexpError, match="no prismatic joint"):
        from_urdf(path, "tip", action_limits=[1, 1], fixed_positions={"j2": 0.1})
    with pytest.raises(TaskexpError, match="not valid URDF"):
        parse_urdf("<robot><link name='a'></robot>")
    with pytest.raises(TaskexpError, match="cannot read URDF"):
        parse_urdf(tmp_path / "missing.urdf")


def test_registry_serves_the_three_robots_with_documented_limits():
    assert {"tiago", "kuka_iiwa", "franka_panda"} <= set(names())
    robot = load("tiago")
    assert isinstance(robot, UrdfRobot) and robot.ee_link == "arm_tool_link" and robot.control_dt == 1 / 25
    np.testing.assert_array_equal(robot.joint_limits.lower, THESIS_LOWER)
    np.testing.assert_array_equal(robot.joint_limits.upper, THESIS_UPPER)
    np.testing.assert_array_equal(robot.action_limits, THESIS_ACTION_LIMITS)
    np.testing.assert_allclose(load("kuka_iiwa").action_limits, KUKA_IIWA_ACTION_LIMITS)
    np.testing.assert_allclose(load("franka_panda").action_limits, [2.175] * 4 + [2.61] * 3)
    urdf_robot = load(str(load("kuka_iiwa").urdf), ee_link="lbr_iiwa_link_7", action_limits=[1.0] * 7)
    assert urdf_robot.n == 7
    with pytest.raises(TaskexpError, match="needs ee_link"):
        load(str(load("kuka_iiwa").urdf))


def test_importing_the_registry_imports_neither_pybullet_nor_torch():
    code = ("import sys, taskexp, taskexp.robots; "
            "assert 'tiago' in taskexp.robots.names(); "
            "print(sorted(m for m in ('pybullet', 'torch', 'taskexp.robots.urdf') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_committed_tiago_urdf_equals_the_generated_text():
    assert URDF_PATH.read_text(encoding="utf-8") == generate_urdf(), \
        "taskexp/data/tiago.urdf is stale: run `python -m taskexp.robots.tiago_model`"


def test_tiago_urdf_uses_the_public_joint_frames():
    facts = json.loads((Path(URDF_PATH).parent / "tiago_arm.json").read_text())
    model = parse_urdf(URDF_PATH)
    for joint in facts["joints"]:
        parsed = model.joint(joint["name"])
        np.testing.assert_allclose(parsed.xyz, joint["xyz"])
        np.testing.assert_allclose(parsed.rpy, np.deg2rad(joint["rpy"]))
        np.testing.assert_allclose(parsed.axis, joint["axis"])
    assert model.joint("torso_lift_joint").type == "fixed"  # the lift is held at one height
    assert [j.name for j in model.path_to("arm_tool_link")][:4] == [
        "base_footprint_joint", "torso_fixed_joint", "torso_lift_joint", "arm_1_joint"]


def test_workspace_bounds_enclose_random_end_effector_positions():
    robot = tiago()
    low, high = robot.workspace_bounds()
    x = robot.fk(robot.sample_configurations(np.random.default_rng(11), 2000))
    assert np.all(x >= low) and np.all(x <= high)
    assert np.all(high - low > 0.5)  # a 7-DoF arm of ~0.8 m reach


def test_entropy_measurement_runs_unchanged_on_tiago(cli, tmp_db):
    code, out, err = cli("entropy", "--env", "tiago-reach", "--power", "-1..1", "--configs", "8",
                         "--samples", "20", "--db", tmp_db, "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert [(r["method"], r["power"]) for r in rows] == [("joint", None), ("jacobian", -1.0), ("jacobian", -0.5),
                                                          ("jacobian", 0.0), ("jacobian", 0.5), ("jacobian", 1.0)]
    analytic = {r["power"]: r["analytic"] for r in rows if r["method"] == "jacobian"}
    # Thesis §4.4: at a fixed E‖u‖², p = 0 maximises the (linearised) local entropy.
    assert analytic[0.0] == max(analytic.values())
    assert all(np.isfinite(r["entropy"]) for r in rows)
