"""The MuJoCo backend of the TIAGo tasks (issue 17): model, kinematics, free-space agreement with
PyBullet's :class:`TiagoSim`, contacts against torso and shelf, joint limits, determinism, the
batched lock-step of the native servo (and the python servo kept beside it)."""

from __future__ import annotations

import mujoco  # type: ignore[import-untyped]
import numpy as np
import pytest

from taskexp.envs.tiago.geometry import ShelfGeometry
from taskexp.envs.tiago.mujoco_sim import (
    SERVO_DAMPING,
    SUBSTEPS,
    MujocoPhysicsSettings,
    MujocoTiagoSim,
    drive,
    end_effectors,
)
from taskexp.envs.tiago.sim import PhysicsSettings, TiagoSim
from taskexp.envs.tiago.sim import drive as pybullet_drive
from taskexp.robots.urdf import UrdfRobot, tiago

#: Measured agreement with PyBullet in free space over 500 smooth random control steps
#: (module docstring of mujoco_sim), either servo: end-effector ≤ 0.46 mm (25 Hz) / 0.31 mm (100 Hz),
#: joint angles ≤ 1.11e-3 / 0.88e-3 rad; MuJoCo follows Δq = Δt·u (native servo within 5.3e-6 rad, the
#: python servo exactly), the difference is PyBullet's own drift.
EE_TOLERANCE = 6e-4
Q_TOLERANCE = 1.5e-3
#: How closely each servo follows Δq = Δt·u over those 500 steps (measured 5.3e-6 / 4.0e-6 rad native,
#: ~1e-14 rad python).
IDEAL_TOLERANCE = {"native": 1e-5, "python": 1e-9}
#: Torso column box in the world frame (as in test_tiago_envs.py).
COLUMN_LOW = np.array([-0.177, -0.115, 0.0985 + 0.195])
COLUMN_HIGH = np.array([0.053, 0.115, 0.0985 + 0.745])


@pytest.fixture(scope="module")
def reach_pair():
    robot = tiago(control_dt=1 / 25)
    mj, pb = MujocoTiagoSim(robot, 25.0), TiagoSim(robot, 25.0, PhysicsSettings(25.0))
    yield robot, mj, pb
    mj.close()
    pb.close()


@pytest.fixture(scope="module")
def python_servo():
    """The python servo's worlds (reaching 100 Hz, shelf 400 Hz), kept beside the native servo."""
    reach, shelf = tiago(control_dt=1 / 25), tiago(control_dt=1 / 100)
    worlds = {"reach": MujocoTiagoSim(reach, 25.0, MujocoPhysicsSettings(SUBSTEPS * 25.0, servo="python")),
              "shelf": MujocoTiagoSim(shelf, 100.0, MujocoPhysicsSettings(SUBSTEPS * 100.0, servo="python"),
                                      ShelfGeometry().obstacles())}
    yield worlds
    for sim in worlds.values():
        sim.close()


@pytest.fixture(scope="module")
def shelf_pair():
    robot = tiago(control_dt=1 / 100)
    obstacles = ShelfGeometry().obstacles()
    mj = MujocoTiagoSim(robot, 100.0, PhysicsSettings(100.0), obstacles)
    pb = TiagoSim(robot, 100.0, PhysicsSettings(100.0), obstacles)
    yield robot, mj, pb
    mj.close()
    pb.close()


def smooth_commands(robot: UrdfRobot, frequency: float, steps: int, seed: int, scale: float = 0.35) -> np.ndarray:
    """Sums of three sinusoids per joint (0.1–0.5 Hz), peak ``scale`` × the action limit: a smooth
    oscillation about the start that stays in free space from the middle of the joint ranges."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] / frequency
    omega, phase, amp = 2 * np.pi * rng.uniform(0.1, 0.5, (3, 7)), rng.uniform(0, 2 * np.pi, (3, 7)), \
        rng.uniform(0.3, 1.0, (3, 7))
    u = sum(amp[k] * omega[k] * np.cos(omega[k] * t + phase[k]) for k in range(3))
    return u / np.max(np.abs(u), axis=0) * robot.action_limits * scale


def rollout(sim, step, q0, commands):
    sim.restore()
    sim.set_joint_angles(q0)
    q, ee, contacts = [], [], 0
    for command in commands:
        q.append(step([sim], command[None])[0].copy())
        ee.append(sim.ee_position())
        contacts += bool(sim.robot_contacts(0.0))
    return np.array(q), np.array(ee), contacts


def middle(robot: UrdfRobot) -> np.ndarray:
    return (robot.joint_limits.lower + robot.joint_limits.upper) / 2


# ---- model ---------------------------------------------------------------------------------------


def test_model_keeps_urdf_links_joints_and_pybullet_settings(shelf_pair, reach_pair, python_servo):
    robot, mj, _ = shelf_pair
    model = mj.model
    names = {model.body(i).name for i in range(model.nbody)}
    assert {"base_footprint", "base_link", "torso_fixed_link", "torso_lift_link", "arm_tool_link"} <= names
    assert [model.joint(i).name for i in range(model.njnt)] == robot.joint_names
    np.testing.assert_array_equal(model.jnt_range, np.stack([robot.joint_limits.lower, robot.joint_limits.upper], 1))
    assert np.all(model.opt.gravity == 0) and model.opt.timestep == pytest.approx(1 / 400)
    assert mj.substeps == 4 and reach_pair[1].substeps == 1  # the native servo's rates: shelf 400 Hz, reaching 25 Hz
    assert {mj.link_of_geom(g) for g in range(model.ngeom)} >= {"floor", "shelf/board_1", "arm_7_link"}
    assert model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE and model.geom("floor").pos[2] == 0.0
    # native servo: joint damping in the discrete integrator, no actuators
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE and model.nu == 0
    np.testing.assert_array_equal(model.dof_damping, [SERVO_DAMPING] * 7)
    python = python_servo["shelf"].model  # python servo: velocity actuators with PyBullet's force range
    assert python.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER and not python.dof_damping.any()
    np.testing.assert_array_equal(python.actuator_forcerange, [[-500.0, 500.0]] * 7)


def test_end_effector_equals_urdf_kinematics(reach_pair):
    robot, mj, _ = reach_pair
    for q in robot.sample_configurations(np.random.default_rng(0), 200, 1.0):
        mj.set_joint_angles(q)
        np.testing.assert_allclose(mj.ee_position(), robot.fk(q), rtol=0, atol=1e-6)


def test_collision_filter_is_pybullets(shelf_pair):
    """No contact between excluded pairs (parent–child, the always-overlapping pairs, fixed links
    among themselves and with floor and shelf); contacts carry TiagoSim's names."""
    robot, mj, _ = shelf_pair
    excluded = {frozenset(pair) for pair in (("arm_1_link", "arm_3_link"), ("arm_5_link", "arm_7_link"))}
    excluded |= {frozenset((j.parent, j.child)) for j in robot.model.joints}
    fixed = {"base_footprint", "base_link", "torso_fixed_link", "torso_lift_link"}
    seen = set()
    for q in robot.sample_configurations(np.random.default_rng(1), 300, 1.0):
        mj.set_joint_angles(q)
        for c in mj.robot_contacts(0.0):
            assert c.robot_link.startswith("arm_") and c.robot_link not in fixed
            if c.other_body == "robot":
                assert frozenset((c.robot_link, c.other_link)) not in excluded
            else:
                assert c.other_link == "-1" and c.other_body in {"floor"} | {b.name for b in mj.obstacles}
            seen.add(c.other_link if c.other_body == "robot" else c.other_body)
    assert {"torso_fixed_link", "torso_lift_link", "base_link"} <= seen
    assert any(name.startswith("shelf/") for name in seen)


def test_start_sampling_returns_free_configurations(shelf_pair):
    _, mj, _ = shelf_pair
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = mj.sample_free_configuration(rng, 0.8)
        assert mj.configuration_is_free(q)
        assert not mj.robot_contacts(0.0)


# ---- dynamics ------------------------------------------------------------------------------------


@pytest.mark.parametrize("servo", ["native", "python"])
@pytest.mark.parametrize("which", ["reach", "shelf"])
def test_free_space_trajectories_agree_with_pybullet(which, servo, reach_pair, shelf_pair, python_servo):
    robot, mj, pb = {"reach": reach_pair, "shelf": shelf_pair}[which]
    if servo == "python":
        mj = python_servo[which]
    frequency = 1 / robot.control_dt
    q0 = middle(robot)
    for seed in range(2):
        commands = smooth_commands(robot, frequency, 500, seed)
        q_mj, ee_mj, contacts_mj = rollout(mj, drive, q0, commands)
        q_pb, ee_pb, contacts_pb = rollout(pb, pybullet_drive, q0, commands)
        assert contacts_mj == contacts_pb == 0
        ideal = q0 + np.cumsum(commands, axis=0) / frequency
        np.testing.assert_allclose(q_mj, ideal, rtol=0, atol=IDEAL_TOLERANCE[servo])
        assert np.abs(q_mj - q_pb).max() < Q_TOLERANCE
        assert np.linalg.norm(ee_mj - ee_pb, axis=1).max() < EE_TOLERANCE
        np.testing.assert_allclose(ee_mj, robot.fk(q_mj), rtol=0, atol=1e-6)


def inverse_kinematics(robot: UrdfRobot, sim, target, clearance: float = 0.02) -> np.ndarray:
    q = robot.sample_configurations(np.random.default_rng(0), 128)
    target = np.asarray(target, dtype=float)
    for _ in range(150):
        x, jac = robot.fk_and_jacobian(q)
        step = jac.swapaxes(-1, -2) @ np.linalg.solve(jac @ jac.swapaxes(-1, -2) + 1e-3 * np.eye(3),
                                                      (target - x)[..., None])
        q = robot.joint_limits.clip(q + np.clip(step[..., 0], -0.2, 0.2))
    for candidate in q[np.argsort(np.linalg.norm(robot.fk(q) - target, axis=-1))]:
        if sim.configuration_is_free(candidate, clearance):
            return candidate
    raise AssertionError(f"no free configuration reaches {target}")


def push(robot: UrdfRobot, sim, step, q0, velocity, steps: int, outside) -> float:
    """Deepest penetration (m, ≥ 0) while the end-effector is driven at ``velocity`` (pseudo-inverse
    command within the action limits); every step's end-effector must satisfy ``outside``, and the arm
    must have touched (a contact within 1 mm) at some step."""
    sim.restore()
    sim.set_joint_angles(q0)
    deepest, touched = 0.0, False
    for _ in range(steps):
        command = np.linalg.pinv(robot.jacobian(sim.joint_angles())) @ np.asarray(velocity, dtype=float)
        command /= max(1.0, float(np.max(np.abs(command) / robot.action_limits)))
        q = step([sim], command[None])[0]
        assert np.all(q >= robot.joint_limits.lower) and np.all(q <= robot.joint_limits.upper)
        assert outside(sim.ee_position()), f"tunnelled: end-effector at {sim.ee_position()}"
        deepest = min([deepest, *(c.distance for c in sim.robot_contacts(0.0))])
        touched |= bool(sim.robot_contacts(1e-3))
    assert touched, "the push never reached the obstacle"
    return -deepest


@pytest.mark.parametrize("speed", [0.3, 1.0])
def test_torso_push_penetrates_no_deeper_than_pybullet(reach_pair, speed):
    robot, mj, pb = reach_pair
    q0 = inverse_kinematics(robot, pb, [0.3, 0.0, 0.6])
    outside = lambda x: not np.all((x > COLUMN_LOW) & (x < COLUMN_HIGH))  # noqa: E731
    depth_mj = push(robot, mj, drive, q0, [-speed, 0.0, 0.0], 60, outside)
    depth_pb = push(robot, pb, pybullet_drive, q0, [-speed, 0.0, 0.0], 60, outside)
    assert 0.0 < depth_mj <= depth_pb  # measured: 9.8 vs 14.6 mm (0.3 m/s), 12.5 vs 15.8 mm (1 m/s)


@pytest.mark.parametrize("speed", [0.3, 1.0, 3.0])
def test_board_push_penetrates_no_deeper_than_pybullet_and_never_tunnels(shelf_pair, speed):
    robot, mj, pb = shelf_pair
    top = ShelfGeometry().board_tops[1]
    q0 = inverse_kinematics(robot, pb, [0.62, -0.25, top + 0.1])
    outside = lambda x: x[2] > top  # noqa: E731
    depth_mj = push(robot, mj, drive, q0, [0.0, 0.0, -speed], 100, outside)
    depth_pb = push(robot, pb, pybullet_drive, q0, [0.0, 0.0, -speed], 100, outside)
    # measured: 0 (touching, no penetration) vs 0.97 mm (0.3 m/s), 1.33 vs 3.03 mm (≥ 1 m/s)
    assert 0.0 <= depth_mj <= depth_pb
    assert mj.ee_position()[2] < top + 0.05  # it did come down onto the board


def bang_bang(robot: UrdfRobot, sim, seconds: int, check) -> tuple[np.ndarray, float]:
    """Every joint at its limit velocity with random signs, each held 1 s, from mid-range: the joints
    that ended a control step on a limit, and the deepest penetration seen (m, ≥ 0). ``check(q)``
    runs after every control step."""
    hold = round(1 / robot.control_dt)
    rng = np.random.default_rng(0)
    on_limit, deepest = np.zeros(7, dtype=bool), 0.0
    sim.restore()
    sim.set_joint_angles(middle(robot))
    for t in range(seconds * hold):
        if t % hold == 0:
            command = np.sign(rng.standard_normal(7)) * robot.action_limits
        q = drive([sim], command[None])[0]
        check(q)
        on_limit |= (q == robot.joint_limits.lower) | (q == robot.joint_limits.upper)
        deepest = min([deepest, *(c.distance for c in sim.robot_contacts(0.0))])
    return on_limit, -deepest


@pytest.mark.parametrize("which", ["reach", "shelf"])
def test_joint_limits_hold_and_are_reached_and_nothing_passes_through(which, reach_pair, shelf_pair):
    """Native servo: full-speed commands held for 1 s drive joints onto their limits (and into torso,
    floor and shelf); the angles never leave the range after a control step (its substeps run inside
    MuJoCo, with the commands clipped so that free motion reaches a limit at most at the step's end),
    and they do end on the limits. No link sinks deep into anything: measured deepest 34.5 mm
    (reaching, 1 substep of 40 ms; PyBullet 19.4 mm) and 2.4 mm (shelf; PyBullet 3.9 mm) over 8 such
    episodes, far less than the torso column (23 cm), the base (54 cm) or a board plus a link (9 cm)."""
    robot, mj, _ = {"reach": reach_pair, "shelf": shelf_pair}[which]
    lower, upper = robot.joint_limits.lower, robot.joint_limits.upper

    def inside(q):
        assert np.all(q >= lower) and np.all(q <= upper)
        np.testing.assert_array_equal(q, mj.joint_angles())

    on_limit, deepest = bang_bang(robot, mj, 8, inside)
    assert on_limit.sum() >= 2
    assert deepest < {"reach": 0.05, "shelf": 0.01}[which]


@pytest.mark.parametrize("which", ["reach", "shelf"])
def test_python_servo_limits_hold_at_every_substep(which, python_servo, monkeypatch):
    """Python servo: the angles never leave the range after any physics substep (hooked after
    ``mj_step2``) and do end on the limits."""
    mj = python_servo[which]
    robot = mj.robot
    lower, upper = robot.joint_limits.lower, robot.joint_limits.upper
    original = mujoco.mj_step2  # the python servo's drive calls it once per world and substep
    substeps = []

    def checked(model, data):
        original(model, data)
        mj._clamp()  # what drive() does after the substep
        assert np.all(mj.data.qpos >= lower) and np.all(mj.data.qpos <= upper)
        substeps.append(1)

    monkeypatch.setattr(mujoco, "mj_step2", checked)
    on_limit, _ = bang_bang(robot, mj, 8, lambda q: None)
    assert len(substeps) == 8 * round(1 / robot.control_dt) * mj.substeps
    assert on_limit.sum() >= 2


def test_same_start_and_commands_give_the_same_trajectory(shelf_pair):
    robot, mj, _ = shelf_pair
    commands = np.random.default_rng(5).uniform(-1, 1, (150, 7)) * robot.action_limits
    q0 = middle(robot)
    first = rollout(mj, drive, q0, commands)
    second = rollout(mj, drive, q0, commands)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])


def test_lock_step_worlds_evolve_as_each_alone():
    robot = tiago(control_dt=1 / 100)
    obstacles = ShelfGeometry().obstacles()
    sims = [MujocoTiagoSim(robot, 100.0, MujocoPhysicsSettings(400.0), obstacles) for _ in range(3)]
    rng = np.random.default_rng(7)
    starts = [sims[0].sample_free_configuration(rng, 0.8) for _ in sims]
    commands = rng.uniform(-1, 1, (100, 3, 7)) * robot.action_limits
    for sim, q0 in zip(sims, starts, strict=True):
        sim.restore()
        sim.set_joint_angles(q0)
    together = np.array([drive(sims, c) for c in commands])
    for i, (sim, q0) in enumerate(zip(sims, starts, strict=True)):
        alone = rollout(sim, drive, q0, commands[:, i])[0]
        np.testing.assert_array_equal(together[:, i], alone)


def test_settings_are_validated():
    from taskexp.errors import TaskexpError

    with pytest.raises(TaskexpError):
        MujocoPhysicsSettings(0.0)
    with pytest.raises(TaskexpError):
        MujocoPhysicsSettings(400.0, integrator="leapfrog")
    with pytest.raises(TaskexpError):
        MujocoPhysicsSettings(310.0).substeps(25.0)
    with pytest.raises(TaskexpError, match="servo must be one of"):
        MujocoPhysicsSettings(100.0, servo="pd")
    with pytest.raises(TaskexpError, match="discrete integrator"):
        MujocoPhysicsSettings(100.0, integrator="Euler")
    assert MujocoPhysicsSettings(100.0, servo="python", integrator="implicitfast").integrator_name == "implicitfast"
    python = MujocoPhysicsSettings.from_pybullet(PhysicsSettings(25.0, preset_velocities=False), 25.0)
    assert python.servo == "python" and python.frequency == 100.0 and not python.preset_velocities
    assert MujocoPhysicsSettings.from_pybullet(PhysicsSettings(100.0), 100.0, obstacles=True).frequency == 400.0


def test_batch_end_effectors_are_the_urdf_kinematics_and_follow_resets():
    """``end_effectors`` right after a drive: the sites the batch computed at the new state (≤ 1e-6 m
    from the URDF kinematics, as ``ee_position``); after a world was changed on its own, the URDF's."""
    robot = tiago(control_dt=1 / 25)
    sims = [MujocoTiagoSim(robot, 25.0) for _ in range(3)]
    rng = np.random.default_rng(2)
    for sim in sims:
        sim.set_joint_angles(middle(robot))
    for _ in range(20):
        q = drive(sims, rng.uniform(-1, 1, (3, 7)) * robot.action_limits)
        ee = end_effectors(sims, q)
        np.testing.assert_allclose(ee, robot.fk(q), rtol=0, atol=1e-6)
        np.testing.assert_array_equal(ee, [sim.ee_position() for sim in sims])
    sims[1].set_joint_angles(robot.sample_configurations(rng, 1, 0.5)[0])
    q = np.array([sim.joint_angles() for sim in sims])
    np.testing.assert_allclose(end_effectors(sims, q), robot.fk(q), rtol=0, atol=1e-12)


def test_worlds_handed_between_locksteps_keep_their_state():
    """A world driven in a group, then alone, then in the group again follows the trajectory it has
    when driven alone throughout (its state moves between the batches' rows and its own data)."""
    robot = tiago(control_dt=1 / 25)
    sims = [MujocoTiagoSim(robot, 25.0) for _ in range(3)]
    reference = MujocoTiagoSim(robot, 25.0)
    rng = np.random.default_rng(4)
    commands = rng.uniform(-1, 1, (90, 3, 7)) * robot.action_limits
    for sim in (*sims, reference):
        sim.set_joint_angles(middle(robot))
    expected = np.array([drive([reference], c[1][None])[0] for c in commands])
    for t, command in enumerate(commands):
        q = drive([sims[1]], command[1][None])[0] if 30 <= t < 60 else drive(sims, command)[1]
        np.testing.assert_array_equal(q, expected[t])
        if t % 10 == 0:
            np.testing.assert_array_equal(sims[1].joint_angles(), expected[t])


def test_pictures_come_from_a_kinematic_mirror(reach_pair):
    _, mj, _ = reach_pair
    from taskexp.envs.tiago.reach import TiagoReachEnv

    mj.set_joint_angles(np.array([0.5, 0.3, 0.0, 1.2, 0.0, 0.0, 0.0]))
    image = mj.render_image(64, 48, TiagoReachEnv.camera, goal=[0.6, -0.25, 0.85])
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8 and image.std() > 0
