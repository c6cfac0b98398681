"""TIAGo reaching and TIAGo shelf environments (thesis Tables A.9, A.11; issue 4): API and
checkers, joint limits, velocity tracking, contacts with torso and shelf, determinism, goal
and start sampling, pictures and the trace figure."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pybullet as pb
import pytest

import taskexp  # noqa: F401  (registers the environments)
from taskexp.envs.tiago import (
    REACH_GOAL_REGION,
    START_RANGE_FRACTION,
    ShelfGeometry,
    TiagoEnv,
    TiagoReachEnv,
    TiagoShelfEnv,
)
from taskexp.envs.tiago.geometry import Box
from taskexp.robots.urdf import UrdfRobot

IDS = {"reach": "taskexp/TiagoReach-v0", "shelf": "taskexp/TiagoShelf-v0"}
CLASSES = {"reach": TiagoReachEnv, "shelf": TiagoShelfEnv}
NORMALIZED_ACTION_ADVICE = r".*(normalized|symmetric).*"  # the thesis' raw rad/s limits are deliberate

#: Documented velocity-tracking tolerance (docs/tiago.md): in free space the joint displacement
#: of one control step equals Δt·u within 1 mrad (measured: at most ~1e-4 rad).
TRACKING_TOLERANCE = 1e-3
#: Documented bound on how deep the arm sinks into the torso column when driven into it at full
#: motor force for seconds (docs/tiago.md: ≈ 1.2 cm with one 40 ms physics step per control step).
TORSO_PUSH_PENETRATION = 0.02
#: A free configuration: arm raised in front of the robot, away from torso, base and floor.
FREE_CONFIGURATION = np.array([0.5, 0.3, 0.0, 1.2, 0.0, 0.0, 0.0])
#: Torso column box in the world frame (tiago_arm.json: centre (-0.062, 0, 0.47) in base_link,
#: base_link 0.0985 m above the floor; size 0.23 × 0.23 × 0.55).
COLUMN_LOW = np.array([-0.177, -0.115, 0.0985 + 0.195])
COLUMN_HIGH = np.array([0.053, 0.115, 0.0985 + 0.745])


@pytest.fixture(scope="module")
def reach():
    env = TiagoReachEnv()
    yield env
    env.close()


@pytest.fixture(scope="module")
def shelf():
    env = TiagoShelfEnv()
    yield env
    env.close()


def inverse_kinematics(env: TiagoEnv, target, seed: int = 0, starts: int = 128, clearance: float = 0.02):
    """A collision-free configuration with the end-effector at ``target`` (batched damped least
    squares from many random starts on the kinematic model, then checked in PyBullet)."""
    robot = env.robot
    q = robot.sample_configurations(np.random.default_rng(seed), starts)
    target = np.asarray(target, dtype=float)
    for _ in range(150):
        x, jac = robot.fk_and_jacobian(q)
        damped = jac @ jac.swapaxes(-1, -2) + 1e-3 * np.eye(3)
        step = jac.swapaxes(-1, -2) @ np.linalg.solve(damped, (target - x)[..., None])
        q = robot.joint_limits.clip(q + np.clip(step[..., 0], -0.2, 0.2))
    errors = np.linalg.norm(robot.fk(q) - target, axis=-1)
    for candidate in q[np.argsort(errors)]:
        if np.linalg.norm(robot.fk(candidate) - target) > 0.01:
            break
        if env.sim.configuration_is_free(candidate, clearance):
            return candidate
    return None


def cartesian_velocity_command(env: TiagoEnv, velocity) -> np.ndarray:
    """Joint velocities moving the end-effector at ``velocity`` (pseudo-inverse), within the limits."""
    q = env.sim.joint_angles()
    command = np.linalg.pinv(env.robot.jacobian(q)) @ np.asarray(velocity, dtype=float)
    return command / max(1.0, float(np.max(np.abs(command) / env.robot.action_limits)))


# ---- API, spaces, checkers ------------------------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(IDS))
def test_registered_env_passes_gymnasium_and_sb3_checkers(kind):
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(IDS[kind])
    assert env.spec.max_episode_steps == 500
    assert isinstance(env.unwrapped, CLASSES[kind])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=NORMALIZED_ACTION_ADVICE)
        gymnasium_check_env(env.unwrapped)
        sb3_check_env(env)
    env.close()


@pytest.mark.parametrize("kind, frequency, obs_size", [("reach", 25, 7), ("shelf", 100, 10)])
def test_spaces_rates_and_physics_follow_the_thesis_tables(kind, frequency, obs_size):
    env = gym.make(IDS[kind]).unwrapped
    limits = np.array([0.975, 0.975, 1.175, 1.175, 0.975, 0.88, 0.88], dtype=np.float32)
    assert env.action_space == gym.spaces.Box(-limits, limits, (7,), np.float32)
    assert env.observation_space.shape == (obs_size,) and env.observation_space.dtype == np.float32
    np.testing.assert_array_equal(env.observation_space.low[:7],
                                  np.float32([-1.17, -1.17, -0.78, -0.39, -2.09, -1.41, -2.09]))
    np.testing.assert_array_equal(env.observation_space.high[:7],
                                  np.float32([1.57, 1.57, 3.92, 2.35, 2.09, 1.41, 2.09]))
    assert env.control_frequency == frequency and env.robot.control_dt == pytest.approx(1 / frequency)
    assert env.goal_radius == 0.1
    assert isinstance(env.robot, UrdfRobot) and env.robot.ee_link == "arm_tool_link"
    physics = pb.getPhysicsEngineParameters(physicsClientId=env.sim.client_id)
    gravity = (physics["gravityAccelerationX"], physics["gravityAccelerationY"], physics["gravityAccelerationZ"])
    assert gravity == (0, 0, 0)
    assert physics["fixedTimeStep"] * env.substeps == pytest.approx(1 / frequency)
    env.close()


@pytest.mark.parametrize("kind", sorted(IDS))
def test_observation_and_info_agree_with_the_kinematic_model(kind, reach, shelf):
    env = {"reach": reach, "shelf": shelf}[kind]
    obs, info = env.reset(seed=4)
    assert obs.dtype == np.float32 and sorted(info) == ["distance", "ee_position", "goal", "in_goal", "q"]
    np.testing.assert_array_equal(obs[:7], info["q"].astype(np.float32))
    if kind == "shelf":
        np.testing.assert_array_equal(obs[7:], info["goal"].astype(np.float32))
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        np.testing.assert_allclose(info["ee_position"], env.robot.fk(info["q"]), atol=1e-6)
        assert info["distance"] == pytest.approx(np.linalg.norm(info["ee_position"] - info["goal"]))
        assert reward == float(info["in_goal"]) and not terminated and not truncated


def test_reward_is_one_inside_the_goal_ball(reach):
    reach.reset(seed=0, options={"q0": FREE_CONFIGURATION})
    ee = reach.sim.ee_position()
    reach.reset(options={"goal": ee + np.array([0.0, 0.0, 0.09])})  # goal 9 cm away: inside the 10 cm ball
    assert reach.step(np.zeros(7))[1] == 1.0
    reach.reset(options={"goal": ee + np.array([0.0, 0.0, 0.11])})
    assert reach.step(np.zeros(7))[1] == 0.0
    reach.reset(seed=0)  # restore a drawn trial for the other tests


# ---- joint limits and velocity tracking -------------------------------------------------------------


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_joint_limits_are_never_exceeded(reach, sign):
    reach.reset(seed=1)
    low, high = reach.observation_space.low, reach.observation_space.high
    at_limit = np.zeros(7, dtype=bool)
    for t in range(120):  # 4.8 s at full speed: enough to reach every limit not blocked by a collision
        command = sign * 10.0 * reach.robot.action_limits  # far beyond the action limits, clipped
        obs = reach.step(command if t % 40 < 30 else -0.3 * command)[0]
        q = reach.sim.joint_angles()
        assert np.all(obs >= low) and np.all(obs <= high)
        assert np.all(q >= reach.robot.joint_limits.lower) and np.all(q <= reach.robot.joint_limits.upper)
        at_limit |= (q == reach.robot.joint_limits.lower) | (q == reach.robot.joint_limits.upper)
    assert at_limit.sum() >= 3  # the drive really pressed joints against their limits


def test_a_command_that_would_leave_the_range_stops_at_the_limit(reach):
    q0 = FREE_CONFIGURATION.copy()
    upper = reach.robot.joint_limits.upper[3]
    q0[3] = upper - 0.01  # elbow 10 mrad below its upper limit
    reach.reset(seed=0, options={"q0": q0})
    command = np.zeros(7)
    command[3] = reach.robot.action_limits[3]  # would move 47 mrad in one step
    reach.step(command)  # clipped to reach the limit within the step: there up to the tracking error
    assert 0.0 <= upper - reach.sim.joint_angles()[3] <= 1e-5
    q = reach.step(command)[0]  # pressing on: the joint stays on the limit and stops
    assert q[3] == np.float32(upper) and upper - reach.sim.joint_angles()[3] <= 1e-8
    assert abs(reach.sim.joint_velocities()[3]) < 1e-6
    reach.reset(seed=0)


@pytest.mark.parametrize("kind", sorted(IDS))
def test_velocity_commands_are_tracked_in_free_space(kind, reach, shelf):
    """Δq = Δt·u per control step within the documented tolerance, for command jumps up to twice
    the action limit, from a raised arm and from drawn start configurations (steps that start or
    end within 3 cm of a collision or at a joint limit are not free space and are skipped)."""
    env = {"reach": reach, "shelf": shelf}[kind]
    rng = np.random.default_rng(2)
    dt, lower, upper = env.robot.control_dt, env.robot.joint_limits.lower, env.robot.joint_limits.upper
    checked = 0
    for start in ({"q0": FREE_CONFIGURATION}, {}, {}, {}):
        env.reset(seed=checked, options=start)
        q = env.sim.joint_angles()
        for _ in range(25):
            command = rng.uniform(-1, 1, 7) * env.robot.action_limits
            free = not env.sim.robot_contacts(0.03)
            env.step(command)
            q_next = env.sim.joint_angles()
            inside = np.all((q + dt * command > lower) & (q + dt * command < upper))
            if free and not env.sim.robot_contacts(0.03) and inside:
                np.testing.assert_allclose(q_next - q, dt * command, rtol=0, atol=TRACKING_TOLERANCE)
                np.testing.assert_allclose(env.sim.joint_velocities(), command, rtol=0, atol=1e-2)
                checked += 1
            q = q_next
    assert checked >= 40


# ---- contacts ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.3, 1.0])
def test_the_arm_cannot_pass_through_the_torso(reach, speed):
    q0 = inverse_kinematics(reach, [0.3, 0.0, 0.6])
    assert q0 is not None
    reach.reset(seed=0, options={"q0": q0})
    touched, deepest = set(), 0.0
    for _ in range(60):  # 2.4 s towards −x: kinematically ≥ 0.72 m, straight through the column
        info = reach.step(cartesian_velocity_command(reach, [-speed, 0.0, 0.0]))[4]
        contacts = reach.sim.robot_contacts(0.0)
        touched |= {link for c in contacts for link in (c.robot_link, c.other_link)
                    if link in ("torso_fixed_link", "torso_lift_link")}
        deepest = min([deepest, *(c.distance for c in contacts)])
        inside = np.all((info["ee_position"] > COLUMN_LOW) & (info["ee_position"] < COLUMN_HIGH))
        assert not inside, f"end-effector inside the torso column at {info['ee_position']}"
    assert touched, "the arm never touched the torso"
    assert deepest > -TORSO_PUSH_PENETRATION  # contacts hold, nothing explodes (docs/tiago.md: ≈ 1.2 cm)
    reach.reset(seed=0)


@pytest.mark.parametrize("speed", [0.3, 1.0, 3.0])
def test_the_end_effector_cannot_pass_through_a_shelf_board(shelf, speed):
    """No tunnelling: driven down onto a board (3 m/s asks for more than the joints can do, so the
    command is the fastest the action limits allow), the end-effector stays above it."""
    board_top = shelf.shelf.board_tops[1]
    q0 = inverse_kinematics(shelf, [0.62, -0.25, board_top + 0.1])
    assert q0 is not None
    shelf.reset(seed=0, options={"q0": q0})
    touched, deepest = False, 0.0
    for _ in range(100):  # 1 s downwards: kinematically ≥ 0.2 m below the board top
        info = shelf.step(cartesian_velocity_command(shelf, [0.0, 0.0, -speed]))[4]
        contacts = shelf.sim.robot_contacts(0.0)
        touched |= any(c.other_body == "shelf/board_1" for c in contacts)
        deepest = min([deepest, *(c.distance for c in contacts)])
        assert info["ee_position"][2] > board_top
    assert touched and deepest > -0.01
    assert shelf.sim.ee_position()[2] < board_top + 0.05  # it did come down onto the board


@pytest.mark.parametrize("kind", sorted(IDS))
def test_full_speed_collisions_do_not_penetrate(kind, reach, shelf):
    """Bang-bang joint commands at the action limits (random signs, each held 1 s) slam the arm into
    itself, the torso, the base, the floor and the shelf: penetrations stay below 1 cm."""
    env = {"reach": reach, "shelf": shelf}[kind]
    hold = 25 if kind == "reach" else 100
    rng = np.random.default_rng(0)
    deepest, contacts = 0.0, 0
    for episode in range(3):
        env.reset(seed=episode)
        for t in range(4 * hold):
            if t % hold == 0:
                command = np.sign(rng.standard_normal(7)) * env.robot.action_limits
            env.step(command)
            found = env.sim.robot_contacts(0.0)
            contacts += bool(found)
            deepest = min([deepest, *(c.distance for c in found)])
    assert contacts > 0 and deepest > -0.01


# ---- determinism and episode semantics -----------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(IDS))
def test_a_seed_fixes_the_whole_trajectory(kind):
    actions = np.random.default_rng(9).uniform(-1, 1, (80, 7)).astype(np.float32)

    def rollout(env, seed):
        obs, info = env.reset(seed=seed)
        out = [obs]
        for action in actions:
            out.append(env.step(action)[0])
        return np.array(out), info["goal"]

    first, second = CLASSES[kind](), CLASSES[kind]()
    trajectory, goal = rollout(first, 5)
    rollout(first, 6)  # an unrelated episode in between must not matter
    again, goal_again = rollout(first, 5)
    other, goal_other = rollout(second, 5)
    np.testing.assert_array_equal(trajectory, again)
    np.testing.assert_array_equal(trajectory, other)
    np.testing.assert_array_equal(goal, goal_again)
    np.testing.assert_array_equal(goal, goal_other)
    assert not np.array_equal(rollout(second, 7)[1], goal)
    first.close()
    second.close()


def test_reach_draws_goal_and_start_once_per_trial(reach):
    obs, info = reach.reset(seed=3)
    reach.step(reach.action_space.high)
    obs_again, info_again = reach.reset()
    np.testing.assert_array_equal(obs, obs_again)
    np.testing.assert_array_equal(info["goal"], info_again["goal"])
    obs_new, info_new = reach.reset(options={"new_trial": True})
    assert not np.array_equal(info_new["goal"], info["goal"]) and not np.array_equal(obs_new, obs)
    _, info_other = reach.reset(seed=4)
    assert not np.array_equal(info_other["goal"], info["goal"])


def test_shelf_draws_goal_and_start_every_episode(shelf):
    shelf.reset(seed=3)
    goals = [shelf.reset()[1]["goal"] for _ in range(5)]
    starts = [shelf.reset()[0][:7] for _ in range(5)]
    assert len({tuple(g) for g in goals}) == 5 and len({tuple(s) for s in starts}) == 5


def test_close_disconnects_the_pybullet_client():
    env = TiagoShelfEnv()
    client = env.sim.client_id
    env.close()
    assert env.sim.client_id is None
    assert pb.getConnectionInfo(physicsClientId=client)["isConnected"] == 0
    env.close()  # idempotent


# ---- goal and start sampling ---------------------------------------------------------------------


def test_reach_goals_are_uniform_in_the_documented_ball(reach):
    rng = np.random.default_rng(0)
    samples = np.array([REACH_GOAL_REGION.sample(rng) for _ in range(4000)])
    radii = np.linalg.norm(samples - REACH_GOAL_REGION.centre, axis=1) / REACH_GOAL_REGION.radius
    assert np.all(radii <= 1.0)
    # uniform in volume: P(r <= ρ) = ρ³
    np.testing.assert_allclose([np.mean(radii <= rho) for rho in (0.5, 0.8)], [0.125, 0.512], atol=0.03)
    np.testing.assert_allclose(samples.mean(axis=0), REACH_GOAL_REGION.centre, atol=0.01)
    goals = np.array([reach.reset(seed=s)[1]["goal"] for s in range(30)])
    assert np.all(REACH_GOAL_REGION.contains(goals))
    reach.reset(seed=0)


def test_shelf_goals_lie_inside_the_shelf_and_clear_of_its_boxes(shelf):
    geometry = shelf.shelf
    region = geometry.goal_region()
    goals = np.array([shelf.reset(seed=s)[1]["goal"] for s in range(40)])
    assert np.all(region.contains(goals))
    assert len({int(np.searchsorted(geometry.board_tops, g[2])) for g in goals}) == 2  # both compartments used
    low, high = region.bounds
    assert low[0] >= geometry.front_x and high[0] <= geometry.back_x
    for box in region.boxes:  # the region keeps the documented margin from every board and wall
        corners = np.array(np.meshgrid(*zip(box.low, box.high, strict=True))).reshape(3, -1).T
        for _, centre, half in geometry.boxes():
            gap = np.max(np.abs(corners - centre) - half, axis=1)  # > 0: outside that box
            assert np.all(gap >= geometry.goal_margin - 1e-9)


def test_box_crossed_by_agrees_with_points_sampled_along_each_segment():
    """``Box.crossed_by`` (slab method) against a dense sampling of every segment's points."""
    box = Box((-0.3, -0.2, -0.1), (0.3, 0.2, 0.1))
    rng = np.random.default_rng(0)
    start, end = rng.uniform(-1, 1, (4000, 3)), rng.uniform(-1, 1, (4000, 3))
    end[:400, 0] = start[:400, 0]  # parallel to the y-z plane: the slab test's special case
    end[400:800, :2] = start[400:800, :2]  # parallel to the z axis
    start[800:900] = rng.uniform(-0.1, 0.1, (100, 3))  # starting inside the box
    t = np.linspace(0.0, 1.0, 4001)[None, :, None]
    points = start[:, None, :] + t * (end - start)[:, None, :]
    sampled = box.contains(points, tolerance=0.0).any(axis=1)
    crossed = box.crossed_by(start, end)
    assert np.all(crossed[sampled])  # a sampled point inside: the segment meets the box
    # the rest may only graze it, between two samples: no sample further than one step away
    outside = np.maximum(np.maximum(np.asarray(box.low) - points, points - np.asarray(box.high)), 0.0)
    gap = np.linalg.norm(outside, axis=-1).min(axis=1)
    step = np.linalg.norm(end - start, axis=1) / 4000
    grazing = crossed & ~sampled
    assert np.all(gap[grazing] <= step[grazing]) and grazing.sum() <= 5
    assert np.all(gap[~crossed] > 0.0)
    assert 0.05 < crossed.mean() < 0.95 and crossed[800:900].all()


@pytest.mark.parametrize("kind", sorted(IDS))
def test_start_configurations_are_collision_free_and_in_the_central_80_percent(kind, reach, shelf):
    env = {"reach": reach, "shelf": shelf}[kind]
    lower, upper = env.robot.joint_limits.lower, env.robot.joint_limits.upper
    centre, half = (lower + upper) / 2, START_RANGE_FRACTION * (upper - lower) / 2
    for seed in range(15):
        q0 = env.reset(seed=seed)[1]["q"]
        assert np.all(np.abs(q0 - centre) <= half + 1e-12)
        assert not env.sim.robot_contacts(0.0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(IDS))
def test_goal_regions_are_reachable_without_collision(kind):
    env = CLASSES[kind]()
    rng = np.random.default_rng(1)
    for i in range(12):
        goal = env.goal_region.sample(rng)
        q = inverse_kinematics(env, goal, seed=i, starts=256, clearance=0.0)
        assert q is not None, f"no collision-free configuration reaches {goal}"
    env.close()


def test_shelf_geometry_is_configurable():
    geometry = ShelfGeometry(front_x=0.6, board_tops=(0.5, 0.8, 1.1, 1.4))
    assert len(geometry.compartments()) == 3 and len(geometry.boxes()) == 3 + 4
    env = TiagoShelfEnv(shelf=geometry)
    goal = env.reset(seed=0)[1]["goal"]
    assert geometry.goal_region().contains(goal) and goal[0] > 0.6
    env.close()


# ---- pictures ----------------------------------------------------------------------------------


def test_render_returns_an_rgb_image_of_the_scene():
    env = gym.make(IDS["shelf"], render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    assert image.std() > 10  # not a blank frame
    env.close()


@pytest.mark.parametrize("env_name, extra", [("tiago-shelf", []), ("tiago-reach", ["--trace", "--steps", "15"])])
def test_show_writes_a_png(cli, tmp_path, env_name, extra):
    out = tmp_path / "scene.png"
    code, _, err = cli("show", "--env", env_name, "--seed", "0", "--width", "200", "--height", "150", "--out", out,
                       *extra)
    assert code == 0, err
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000


def test_show_refuses_the_planar_env_and_bad_options_with_one_line_errors(cli, tmp_path):
    code, _, err = cli("show", "--env", "planar-reach", "--out", tmp_path / "x.png")
    assert code == 2 and "no 3-D scene" in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("show", "--env", "tiago-reach", "--trace", "--policy", tmp_path / "none.zip",
                       "--out", tmp_path / "x.png")
    assert code == 2 and "does not exist" in err and "Traceback" not in err
    code, _, err = cli("show", "--env", "tiago-reach", "--out", tmp_path / "x.jpg")
    assert code == 2 and ".png" in err


@pytest.mark.parametrize("env_name", ["planar-reach", "tiago-reach"])
def test_plot_traces_writes_the_nsr_figure(cli, tmp_path, env_name):
    out = tmp_path / "traces.png"
    code, _, err = cli("plot", "traces", "--env", env_name, "--nsr", "0,90", "--steps", "60", "--out", out)
    assert code == 0, err
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_nsr_traces_share_start_and_seed_and_differ_by_nsr():
    from taskexp.reporting.traces import nsr_traces
    from taskexp.robots import load

    robot = load("tiago")
    start = robot.sample_configurations(np.random.default_rng(0), 1, 0.8)[0]
    traces = nsr_traces(robot, start, [0, 90, 0], 40, seed=3)
    assert traces.shape == (3, 41, 3)
    np.testing.assert_allclose(traces[:, 0], robot.fk(start)[None].repeat(3, 0))
    np.testing.assert_array_equal(traces[0], traces[2])  # same NSR, same seed → same trace
    assert not np.allclose(traces[0], traces[1])
    # Fig. 4.9: with 90 % NSR less effort goes into the null space, so the end-effector moves farther per step.
    speed = np.linalg.norm(np.diff(traces, axis=1), axis=-1).mean(axis=1)
    assert speed[1] > speed[0]
