"""The v1 TIAGo tasks (issue 16): the TIAGo++ right arm (robot v1) in reaching and in the redesigned shelf.

The v0 tasks stay as they were (tests/test_tiago_envs.py); here: the versioned registration, the robot
each version builds, the v1 shelf's design rules (docs/tiago.md § "The shelf (v1)") and the v1 goal
regions' reachability.
"""

from __future__ import annotations

import itertools
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import taskexp  # noqa: F401  (registers the environments)
from taskexp.agents.config import RunConfig
from taskexp.envs import get_env_spec
from taskexp.envs.tiago import TiagoReachEnv, TiagoShelfEnv
from taskexp.envs.tiago.geometry import SHELF_V0, SHELF_V1, shelf_geometry
from taskexp.errors import TaskexpError
from taskexp.methods.bias_init import bias_prior, goal_region
from test_tiago_envs import inverse_kinematics

THESIS_LOWER = [-1.17, -1.17, -0.78, -0.39, -2.09, -1.41, -2.09]
THESIS_UPPER = [1.57, 1.57, 3.92, 2.35, 2.09, 1.41, 2.09]


@pytest.mark.parametrize(("name", "gym_id", "robot"), [
    ("tiago-reach", "taskexp/TiagoReach-v0", "tiago"), ("tiago-shelf", "taskexp/TiagoShelf-v0", "tiago"),
    ("tiago-reach-v1", "taskexp/TiagoReach-v1", "tiago-dual-right"),
    ("tiago-shelf-v1", "taskexp/TiagoShelf-v1", "tiago-dual-right")])
def test_each_version_builds_its_robot(name, gym_id, robot):
    spec = get_env_spec(name)
    assert spec.gym_id == gym_id and spec.robot == robot and spec.task == name.removesuffix("-v1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium: "TiagoShelf-v0 is out of date" (it is, deliberately)
        env = gym.make(gym_id)
    try:
        assert env.unwrapped.robot.name == robot and env.unwrapped.version == spec.version
        np.testing.assert_allclose(env.unwrapped.robot.joint_limits.lower, THESIS_LOWER)
        np.testing.assert_allclose(env.unwrapped.robot.joint_limits.upper, THESIS_UPPER)
    finally:
        env.close()


@pytest.mark.parametrize("env_class", [TiagoReachEnv, TiagoShelfEnv])
def test_v1_environments_pass_gymnasiums_checker(env_class):
    env = env_class(version=1)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*(normalized|symmetric).*")  # the thesis' rad/s limits
        check_env(env, skip_render_check=True)
    env.close()


def test_an_unknown_version_is_a_one_line_error():
    with pytest.raises(TaskexpError, match="unknown TIAGo task version 7"):
        TiagoShelfEnv(version=7)


def test_v1_shelf_design_rules():
    """docs/tiago.md: the goal region keeps its margin from every board and wall, the well-informed bias
    centre lies in free space inside the shelf (v0's lay inside the middle board), 2σ covers every goal."""
    assert shelf_geometry(0) is SHELF_V0 and shelf_geometry(1) is SHELF_V1
    region = SHELF_V1.goal_region()
    corners = np.array([corner for box in region.boxes
                        for corner in itertools.product(*zip(box.low, box.high, strict=True))])
    for name, centre, half in SHELF_V1.boxes():
        gap = np.maximum(np.abs(corners - centre) - half, 0.0)
        assert np.all(np.linalg.norm(gap, axis=1) >= SHELF_V1.goal_margin - 1e-9), name
    boards = SHELF_V1.obstacles()
    for init in ("well-informed", "shifted", "wide"):
        centre = bias_prior("tiago-shelf-v1", init).centre
        assert not any(np.all(np.abs(centre - box.centre) <= box.half_extents) for box in boards), init
    prior = bias_prior("tiago-shelf-v1", "well-informed")
    assert np.all(np.linalg.norm(corners - prior.centre, axis=1) <= 2 * prior.sigma + 1e-9)
    # the v0 scene's well-informed centre does lie inside its middle board (the diagnosis' finding)
    v0 = bias_prior("tiago-shelf", "well-informed").centre
    assert any(np.all(np.abs(v0 - box.centre) <= box.half_extents) for box in SHELF_V0.obstacles())
    assert goal_region("tiago-shelf-v1").centre.tolist() == pytest.approx(SHELF_V1.centre.tolist())


def test_v1_goals_lie_in_the_v1_shelf():
    env = TiagoShelfEnv(version=1)
    goals = np.array([env.reset(seed=seed)[1]["goal"] for seed in range(20)])
    assert np.all(SHELF_V1.goal_region().contains(goals))
    env.close()


def test_v1_runs_configure_like_v0_runs():
    config = RunConfig("tiago-shelf-v1", "tsb", std=1.0, seed=0, steps=3_000_000)
    assert config.hyperparameters == RunConfig("tiago-shelf", "tsb", std=1.0, seed=0, steps=3_000_000).hyperparameters
    assert RunConfig("tiago-reach-v1", "taas", std=1.0, seed=0, steps=1000, nsr=50).trainer == "batched"


@pytest.mark.slow
@pytest.mark.parametrize("env_class", [TiagoReachEnv, TiagoShelfEnv])
def test_v1_goal_regions_are_reachable_without_collision(env_class):
    env = env_class(version=1)
    rng = np.random.default_rng(1)
    for i in range(12):
        goal = env.goal_region.sample(rng)
        assert inverse_kinematics(env, goal, seed=i, starts=256, clearance=0.0) is not None, goal
    env.close()
