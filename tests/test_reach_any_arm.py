"""One reaching task on any serial arm from its URDF (issue 20, docs/arms.md): ``--env reach --robot ...``."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from taskexp.envs import env_id, get_env_spec
from taskexp.envs.tiago.arm import ArmReachEnv
from taskexp.envs.tiago.reach import TiagoReachEnv
from taskexp.envs.tiago.shelf import TiagoShelfEnv
from taskexp.errors import TaskexpError

#: Recorded before issue 20 changed the simulator layer (TiagoSim / MujocoTiagoSim took TIAGo constants):
#: the last observation after 120 steps of seeded random commands (``_rollout``) and the trial's goal.
REFERENCE = {
    (TiagoReachEnv, 1, "pybullet", 0): (
        [1.113121986389, 0.771052420139, 1.517607212067, 0.836582124233, 0.261743307114, 0.992844760418,
         0.984857499599], [0.479619258713, -0.46010696431, 0.858996900721]),
    (TiagoReachEnv, 0, "pybullet", 7): (
        [0.257923185825, 0.863733112812, -0.154280647635, 2.198387861252, 0.875384688377, 0.338161468506,
         -0.833728730679], [0.600369172908, -0.160345520519, 0.767730363662]),
    (TiagoShelfEnv, 1, "pybullet", 0): (
        [-0.832571923733, 0.925531029701, -0.27595487237, 1.307246685028, -1.089663028717, 0.826727747917,
         0.155365645885, 0.462374418974, -0.725415885448, 0.588594377041],
        [0.462374405652, -0.725415885638, 0.588594370475]),
    # MuJoCo: re-recorded with issue 17's native servo (the MuJoCo backend's physics changed; no stored run uses it)
    (TiagoReachEnv, 1, "mujoco", 0): (
        [1.098797082901, 0.759937822819, 1.535784721375, 0.845206677914, 0.127884402871, 1.011306881905,
         1.123279809952], [0.479619258713, -0.46010696431, 0.858996900721]),
}


def _rollout(env, seed: int, steps: int = 120, options: dict | None = None):
    observation, info = env.reset(seed=seed, options=options)
    rng = np.random.default_rng(seed + 1000)
    limits = env.action_space.high
    observations, rewards, distances = [observation], [], [info["distance"]]
    for _ in range(steps):
        observation, reward, _, _, info = env.step(rng.uniform(-1.5, 1.5, size=limits.shape) * limits)
        observations.append(observation)
        rewards.append(reward)
        distances.append(info["distance"])
    return np.array(observations), np.array(rewards), np.array(distances)


@pytest.mark.parametrize("key", list(REFERENCE), ids=lambda key: f"{key[0].__name__}-v{key[1]}-{key[2]}-{key[3]}")
def test_tiago_tasks_reproduce_the_trajectories_recorded_before_the_profiles(key):
    cls, version, physics, seed = key
    env = cls(version=version, physics=physics)
    try:
        observations, _, _ = _rollout(env, seed)
        last, goal = REFERENCE[key]
        np.testing.assert_allclose(observations[-1], last, rtol=0, atol=1e-11)
        np.testing.assert_allclose(env.goal, goal, rtol=0, atol=1e-11)
    finally:
        env.close()


def test_reach_on_tiago_is_tiago_reach_v1_exactly():
    """``--robot tiago`` is the TIAGo profile: robot v1, the thesis' goal ball, the committed exclusions."""
    arm, tiago = ArmReachEnv(robot="tiago"), TiagoReachEnv(version=1)
    try:
        assert arm.profile == tiago.profile
        assert arm.goal_region == tiago.goal_region and arm.camera == tiago.camera
        for seed, options in ((0, None), (3, None), (5, "at-start")):
            if options == "at-start":  # a goal at the start: rewarded steps
                _, info = tiago.reset(seed=seed)
                options = {"goal": info["ee_position"] + 0.03}
            a, b = _rollout(arm, seed, 80, options), _rollout(tiago, seed, 80, options)
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)
        assert a[1].sum() > 0
    finally:
        arm.close()
        tiago.close()
    spec, v1 = get_env_spec(env_id("reach", "tiago-dual-right")), get_env_spec("tiago-reach-v1")
    assert spec.name == "reach[tiago]" and spec.horizon == v1.horizon and spec.gamma == v1.gamma
    assert spec.hyperparameters == v1.hyperparameters


def test_reach_on_tiago_vector_env_matches_tiago_reach_v1():
    from taskexp.agents.environments import make_vec_env

    arm, tiago = make_vec_env("reach[tiago]", 2, seed=4), make_vec_env("tiago-reach-v1", 2, seed=4)
    try:
        np.testing.assert_array_equal(arm.reset(), tiago.reset())
        rng = np.random.default_rng(0)
        for _ in range(30):
            action = rng.uniform(-1, 1, (2, 7))
            for x, y in zip(arm.step(action)[:3], tiago.step(action)[:3], strict=True):
                np.testing.assert_array_equal(x, y)
    finally:
        arm.close()
        tiago.close()


@pytest.mark.parametrize("robot", ["panda", "kuka-iiwa"])
def test_arms_pass_gymnasium_and_sb3_env_checks(robot):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = ArmReachEnv(robot=robot)
    try:
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
        observation, info = env.reset(seed=1)
        assert env.observation_space.contains(observation)
        assert env.goal_region.contains(info["goal"][None])[0]
        assert env.sim.configuration_is_free(info["q"], 0.0)
        assert env.sim.robot_contacts(0.0) == [] or min(c.distance for c in env.sim.robot_contacts(0.0)) >= 0
    finally:
        env.close()


@pytest.mark.parametrize("robot", ["panda", "kuka-iiwa"])
def test_goal_ball_is_in_front_of_the_shoulder_and_reached_collision_free(robot):
    from taskexp.envs.tiago.arm import _check_points, derived_goal_ball, inverse_kinematics
    from taskexp.envs.tiago.sim import PhysicsSettings, TiagoSim
    from taskexp.robots.profile import arm_profile

    profile = arm_profile(robot)
    ball, _ = derived_goal_ball(profile)
    centre = np.asarray(ball.centre)
    assert centre[0] > 0 and centre[1] == 0 and ball.radius > 0.1 and centre[2] - ball.radius >= 0.1 - 1e-12
    robot_model = profile.robot()
    sim = TiagoSim(robot_model, 25.0, PhysicsSettings(25.0), model=profile)
    try:
        q = robot_model.sample_configurations(np.random.default_rng(5), 1500, 1.0)  # other draws than the rule's
        q = q[[sim.configuration_is_free(row, 0.0) for row in q]]
        for goal in _check_points(centre, ball.radius)[:10]:
            nearest = np.argsort(np.linalg.norm(robot_model.fk(q) - goal, axis=-1))[:32]
            solved = inverse_kinematics(robot_model, q[nearest], goal)
            ok = [sim.configuration_is_free(row, 0.0) for row in solved
                  if np.linalg.norm(robot_model.fk(row) - goal) <= 1e-3]
            assert any(ok), goal
    finally:
        sim.close()


def test_derived_profiles_exclude_parent_child_and_always_overlapping_pairs_only():
    from taskexp.envs.tiago.sim import with_exclusions
    from taskexp.robots.profile import arm_profile

    panda = with_exclusions(arm_profile("panda"))
    assert panda.fixed_links == ("panda_link0",)
    assert set(panda.self_collision_excluded_pairs or ()) == {("panda_link7", "panda_hand"),
                                                              ("panda_leftfinger", "panda_rightfinger")}
    assert with_exclusions(arm_profile("kuka-iiwa")).self_collision_excluded_pairs == ()


#: Measured (mujoco 4.2.0, PyBullet 3.2.7; 500 steps of smooth commands from the middle of the joint ranges):
#: MuJoCo follows the commanded velocities to 4e-5 rad on both arms, PyBullet's motors lag by up to 4.2e-3 rad
#: (Panda joint 3) and 0.9e-3 rad (iiwa); the end-effectors differ by up to 2.7 mm (Panda) and 0.5 mm (iiwa).
ARM_TOLERANCES = {"panda": (5e-3, 3e-3), "kuka-iiwa": (1.2e-3, 7e-4)}


@pytest.mark.parametrize("robot", ["panda", "kuka-iiwa"])
def test_mujoco_runs_each_arm_as_pybullet_does_in_free_space(robot):
    """Both engines run both arms (the Panda's fingers welded in MuJoCo, held in PyBullet): the same smooth
    commands from the same start give the commanded trajectory in MuJoCo, PyBullet's within its motors' lag,
    and MuJoCo's end-effector is the URDF kinematics."""
    from taskexp.agents.config import RunConfig

    assert RunConfig("reach", "ppo", 1.0, 0, 1000, physics="mujoco", robot=robot).physics == "mujoco"
    envs = {physics: ArmReachEnv(robot=robot, physics=physics) for physics in ("mujoco", "pybullet")}
    try:
        arm = envs["mujoco"].robot
        q0 = (arm.joint_limits.lower + arm.joint_limits.upper) / 2
        rng = np.random.default_rng(0)
        t = np.arange(500)[:, None] / 25.0
        omega, phase, amp = 2 * np.pi * rng.uniform(0.1, 0.5, (3, arm.n)), rng.uniform(0, 2 * np.pi, (3, arm.n)), \
            rng.uniform(0.3, 1.0, (3, arm.n))
        u = sum(amp[k] * omega[k] * np.cos(omega[k] * t + phase[k]) for k in range(3))
        u = u / np.abs(u).max(axis=0) * arm.action_limits * 0.35
        paths = {}
        for physics, env in envs.items():
            env.reset(seed=0)
            env.sim.set_joint_angles(q0)
            q, ee = [], []
            for command in u:
                terminated = env.step(command)[2]
                assert not env.sim.robot_contacts(0.0) and not terminated
                q.append(env.sim.joint_angles())
                ee.append(env.sim.ee_position())
            paths[physics] = np.array(q), np.array(ee)
        (q_mj, ee_mj), (q_pb, ee_pb) = paths["mujoco"], paths["pybullet"]
        np.testing.assert_allclose(q_mj, q0 + np.cumsum(u, axis=0) / 25.0, rtol=0, atol=1e-4)
        np.testing.assert_allclose(ee_mj, arm.fk(q_mj), rtol=0, atol=1e-6)
        q_tolerance, ee_tolerance = ARM_TOLERANCES[robot]
        assert np.abs(q_mj - q_pb).max() < q_tolerance
        assert np.linalg.norm(ee_mj - ee_pb, axis=1).max() < ee_tolerance
    finally:
        for env in envs.values():
            env.close()


# --- entropy closed forms on the arms (as tests/test_noise_and_entropy.py checks them) ------------


@pytest.mark.parametrize("robot", ["panda", "kuka-iiwa"])
def test_linearised_entropy_is_maximal_at_power_zero_on_the_arms(robot):
    """At E‖u‖² fixed the closed-form entropy of J Σ_u Jᵀ peaks at p = 0 and beats joint-space sampling by
    (m/2) log(n/m) (eq. 4.4), at every configuration of the arm."""
    from taskexp.exploration.gaussian import gaussian_entropy_of_covariance
    from taskexp.exploration.measure import robot_for_env
    from taskexp.exploration.noise import JointSpaceNoise, TaskSpaceNoise

    arm = robot_for_env(env_id("reach", robot))
    jacobians = arm.jacobian(arm.sample_configurations(np.random.default_rng(2), 20))
    m, n = 3, arm.n
    for jacobian in jacobians:
        def entropy(noise, jacobian=jacobian):
            return float(gaussian_entropy_of_covariance(jacobian @ noise.covariance(jacobian) @ jacobian.T))

        grid = np.round(np.linspace(-2, 2, 9), 12)
        values = np.array([entropy(TaskSpaceNoise.for_mean_squared_norm(jacobian, p, 0.5)) for p in grid])
        assert np.all(values <= values[grid == 0][0] + 1e-9)
        joint = entropy(JointSpaceNoise.for_mean_squared_norm(0.5, n))
        assert values[grid == 0][0] - joint == pytest.approx(m / 2 * math.log(n / m), abs=1e-9)


@pytest.mark.parametrize("robot", ["panda", "kuka-iiwa"])
@pytest.mark.parametrize("method,power,nsr,scaling", [("joint", None, None, None),
                                                      ("jacobian", 0.0, None, "per-config"),
                                                      ("jacobian", 1.0, None, "mean"), ("taas", 0.0, 90.0, None)])
def test_local_estimator_converges_to_the_closed_form_on_the_arms(robot, method, power, nsr, scaling):
    """With Δt = 1e-5 the step is linear and unclipped: the fitted entropy meets the row's closed form."""
    from taskexp.exploration.measure import EntropySpec, measure_local
    from taskexp.robots.profile import arm_profile

    arm = arm_profile(robot).robot(control_dt=1e-5)
    configs, samples = 20, 1000
    spec = EntropySpec(env_id("reach", robot), method, power, nsr, "local", 0.5, configs, samples, seed=3,
                       norm_scaling=scaling)
    row = measure_local(spec, arm)
    assert row.rms_action_norm == pytest.approx(math.sqrt(0.5), rel=0.05)
    tolerance = 4 * math.sqrt(3 / (2 * samples * configs)) + 2 * 3 * 4 / (4 * samples)
    assert row.entropy == pytest.approx(row.analytic, abs=tolerance)


def test_entropy_cli_on_an_arm_stores_the_env_with_its_robot(cli, tmp_db):
    code, out, _ = cli("entropy", "--env", "reach", "--robot", "panda", "--power", "0", "--configs", "5",
                       "--json", "--db", tmp_db)
    assert code in (0, None)
    assert len(json.loads(out)) == 2
    from taskexp.storage import Database

    jobs = Database(tmp_db, create=False).latest_results("entropy", "entropy")
    assert {job.config["env"] for job, _ in jobs} == {"reach[panda]"} and len(jobs) == 2


# --- configuration and job keys -----------------------------------------------------------------


def test_run_config_stores_the_robot_only_where_set(tmp_path):
    from taskexp.agents.config import RunConfig

    plain = RunConfig("tiago-reach-v1", "ppo", 1.0, 0, 1000).to_config()
    assert "robot" not in plain and "ee_link" not in plain and "robot_sha256" not in plain
    named = RunConfig("reach", "ppo", 1.0, 0, 1000, robot="tiago-dual-right").to_config()
    assert named["robot"] == "tiago" and "robot_sha256" not in named and "ee_link" not in named
    assert RunConfig.from_config(named).to_config() == named
    urdf = _kuka_copy(tmp_path)
    config = RunConfig("reach", "ppo", 1.0, 0, 1000, robot=str(urdf)).to_config()
    assert config["robot"] == str(urdf.resolve()) and len(config["robot_sha256"]) == 64
    assert RunConfig.from_config(config).to_config() == config
    urdf.write_text(urdf.read_text() + "\n<!-- changed -->\n")
    with pytest.raises(TaskexpError, match="has changed since"):
        RunConfig.from_config(config)
    changed = RunConfig("reach", "ppo", 1.0, 0, 1000, robot=str(urdf)).to_config()
    assert changed["robot_sha256"] != config["robot_sha256"]


@pytest.mark.parametrize("kwargs,fragment", [
    ({}, "needs --robot"),
    ({"robot": "ur5"}, "unknown robot"),
    ({"env": "tiago-reach-v1", "robot": "panda"}, "takes no --robot"),
    ({"robot": "panda", "ee_link": "nope"}, "no link named 'nope'"),
])
def test_run_config_refuses_bad_robots(kwargs, fragment):
    from taskexp.agents.config import RunConfig

    values = {"env": "reach", "method": "ppo", "std": 1.0, "seed": 0, "steps": 1000, **kwargs}
    with pytest.raises(TaskexpError, match=fragment):
        RunConfig(**values)


# --- bad URDFs: one line naming the file and the problem, exit 2, nothing stored ------------------

JOINT = ('<joint name="j{i}" type="{type}"><parent link="l{p}"/><child link="l{i}"/><origin xyz="0 0 0.3"/>'
         '<axis xyz="0 0 1"/>{limit}</joint>')
LIMIT = '<limit lower="-1" upper="1" velocity="1" effort="10"/>'


def _urdf(joints: list[tuple[str, str]]) -> str:
    links = "".join(f'<link name="l{i}"/>' for i in range(len(joints) + 1))
    body = "".join(JOINT.format(i=i + 1, p=i, type=kind, limit=limit) for i, (kind, limit) in enumerate(joints))
    return f'<?xml version="1.0"?><robot name="arm">{links}{body}</robot>'


BAD_URDFS = [
    ("<robot name='arm'><link name='a'>", [], "not valid URDF XML"),
    (_urdf([("fixed", ""), ("fixed", "")]), [], "no revolute chain"),
    (_urdf([("revolute", LIMIT), ("revolute", LIMIT)]), ["--ee-link", "tool"], "no link named 'tool'"),
    (_urdf([("revolute", LIMIT), ("revolute", "")]), [], "joints without a positive velocity limit: j2"),
    (_urdf([("revolute", LIMIT), ("revolute", '<limit velocity="1" effort="1"/>')]), [],
     "joints without finite position limits (lower < upper): j2"),
    (_urdf([("revolute", LIMIT), ("continuous", '<limit velocity="1" effort="1"/>')]), [],
     "joints without finite position limits"),
    (_urdf([("revolute", '<limit lower="x" upper="1" velocity="1"/>')]), [], "not a valid URDF"),
]


@pytest.mark.parametrize("command", ["train", "entropy", "show"])
@pytest.mark.parametrize("text,extra,fragment", BAD_URDFS, ids=[case[2][:24] for case in BAD_URDFS])
def test_bad_urdfs_are_one_line_errors_that_store_nothing(cli, tmp_path, command, text, extra, fragment):
    urdf = tmp_path / "bad_arm.urdf"
    urdf.write_text(text)
    database = tmp_path / "db.sqlite"
    argv = {"train": ["train", "--steps", "1000"], "entropy": ["entropy", "--power", "0"],
            "show": ["show", "--out", str(tmp_path / "x.png")]}[command]
    code, out, err = cli(*argv, "--env", "reach", "--robot", str(urdf), *extra, "--db", str(database)) \
        if command != "show" else cli(*argv, "--env", "reach", "--robot", str(urdf), *extra)
    lines = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(urdf) in lines[0], err
    assert fragment in lines[0], lines[0]
    assert not database.exists() and not (tmp_path / "x.png").exists()


def test_a_missing_urdf_is_a_one_line_error(cli, tmp_path):
    code, _, err = cli("train", "--env", "reach", "--robot", str(tmp_path / "none.urdf"), "--db",
                       str(tmp_path / "db.sqlite"))
    assert code == 2 and "none.urdf: no such URDF file" in err and not (tmp_path / "db.sqlite").exists()


# --- training runs ----------------------------------------------------------------------------------


def _kuka_copy(tmp_path: Path) -> Path:
    """pybullet_data's kuka_iiwa folder (URDF and meshes) copied into ``tmp_path``, the URDF renamed."""
    from taskexp.robots.urdf import pybullet_data_urdf

    folder = tmp_path / "kuka"
    if not folder.exists():
        shutil.copytree(pybullet_data_urdf("kuka_iiwa/model.urdf").parent, folder)
    target = folder / "arm.urdf"
    if not target.exists():
        (folder / "model.urdf").rename(target)
    return target


@pytest.mark.parametrize("robot", ["panda", "urdf"])
def test_train_on_an_arm_finishes_and_stores_its_rows(cli, tmp_path, robot):
    from taskexp.storage import Database

    name = str(_kuka_copy(tmp_path)) if robot == "urdf" else robot
    database = tmp_path / "runs.sqlite"
    code, out, err = cli("train", "--env", "reach", "--robot", name, "--method", "ppo", "--steps", "2000",
                         "--trainer", "sb3", "--no-save-policy", "--db", str(database))  # (batched: test_arm_batched)
    assert code in (0, None), err
    assert "deterministic: success=" in out
    db = Database(str(database), create=False)
    (job, _), *_ = db.latest_results("train", "eval", env="reach")
    assert job.config["robot"] == (name if robot == "panda" else str(Path(name).resolve()))
    assert (robot == "urdf") == ("robot_sha256" in job.config)
    code, out, _ = cli("train", "--env", "reach", "--robot", name, "--method", "ppo", "--steps", "2000",
                       "--trainer", "sb3", "--no-save-policy", "--db", str(database))
    assert code in (0, None) and "reused" not in out  # (the reuse note goes to stderr)


def test_tsb_on_an_arm_trains_and_every_reading_command_finds_its_runs(cli, tmp_path):
    """TSB (the goal ball of the arm), then report, plot bias/curves and show on the arm's env id; runs of
    another arm are reported apart."""
    database = str(tmp_path / "runs.sqlite")
    for robot, method in (("kuka-iiwa", "tsb"), ("panda", "rrl")):
        code, _, err = cli("train", "--env", "reach", "--robot", robot, "--method", method, "--steps", "1000",
                           "--no-save-policy", "--db", database)
        assert code in (0, None), err
    code, out, err = cli("report", "--table", "success", "--env", "reach", "--robot", "kuka-iiwa", "--format", "csv",
                         "--db", database)
    assert code in (0, None), err
    assert "tsb:" in out and "rrl" not in out
    code, out, err = cli("sweep", "--env", "reach", "--robot", "panda", "--method", "ppo,taas,rrl,tsb", "--std", "1",
                         "--seeds", "2", "--steps", "1000", "--dry-run", "--db", database)
    assert code in (0, None) and "15 jobs to run (1 of 16 stored)" in out, (out, err)
    for argv in (("plot", "bias", "--env", "reach[kuka-iiwa]", "--seed", "0"),
                 ("plot", "curves", "--env", "reach[panda]", "--method", "rrl"),
                 ("show", "--env", "reach", "--robot", "kuka-iiwa", "--bias-init", "well-informed,shifted")):
        target = tmp_path / f"{argv[1]}.png"
        code, _, err = cli(*argv, "--out", str(target), *(("--db", database) if argv[0] == "plot" else ()))
        assert code in (0, None) and target.stat().st_size > 0, err
