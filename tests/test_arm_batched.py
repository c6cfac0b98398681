"""The batched trainer on any arm's reaching task (``--env reach --robot ...``; docs/arms.md, docs/batched.md).

The group environment of ``reach[panda]`` is the per-seed ``make_vec_env`` copies side by side; short batched
TAAS and PPO runs train and store their rows; a seed trained alone equals the same seed in a group of two, bit
for bit; groups are keyed by the arm (robot, end-effector, URDF content, physics), so two arms never share one.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import torch

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import env_kwargs, make_vec_env
from taskexp.envs import ARM_GROUP_SIZE, env_id, get_env_spec
from taskexp.errors import TaskexpError
from taskexp.jobs.sweep import plan_tasks
from taskexp.trainers.batched import BatchedPPO, check_group, get_group_env, group_key, plan_groups
from taskexp.trainers.registry import default_trainer

PANDA = "reach[panda]"


def small_config(method: str, seed: int, std: float = 1.0, nsr: float = 50.0, robot: str = "panda",
                 steps: int = 10**6, **extra: Any) -> RunConfig:
    """A reach run with small updates: 2 copies per agent, 2 epochs of minibatches of 100 (10 per epoch)."""
    hp = replace(get_env_spec("reach").hyperparameters, episodes_per_update=2, n_epochs=2, batch_size=100)
    options: dict[str, Any] = {"nsr": nsr} if method == "taas" else {}
    return RunConfig("reach", method, std=std, seed=seed, steps=steps, trainer="batched", hyperparameters=hp,
                     curve_every=3, curve_episodes=2, eval_episodes=2, robot=robot, **options, **extra)


# ---- the capability ---------------------------------------------------------------------------------


def test_every_arm_spec_carries_the_batched_capability_and_its_group_size():
    assert get_env_spec("reach").group_size == ARM_GROUP_SIZE
    sizes = {robot: get_env_spec(env_id("reach", robot)).group_size for robot in ("panda", "kuka-iiwa", "tiago")}
    assert sizes == {"panda": 4, "kuka-iiwa": 9, "tiago": 10}
    assert get_env_spec(env_id("reach", "tiago")).group_size == get_env_spec("tiago-reach-v1").group_size
    # ppo and taas run batched by default (no reach run is stored with the sb3 trainer); rrl and tsb only when asked
    assert [default_trainer(PANDA, method) for method in ("ppo", "taas", "rrl", "tsb", "colored")] == \
        ["batched", "batched", "sb3", "sb3", "sb3"]
    assert RunConfig("reach", "taas", 1.0, 0, 1000, robot="panda", nsr=50).trainer == "batched"
    assert RunConfig("reach", "tsb", 1.0, 0, 1000, robot="kuka-iiwa", trainer="batched").trainer == "batched"
    assert RunConfig("reach", "ppo", 1.0, 0, 1000, robot="kuka-iiwa", physics="mujoco",
                     trainer="batched").physics == "mujoco"
    assert RunConfig("reach", "ppo", 1.0, 0, 1000, robot="panda", physics="mujoco",
                     trainer="batched").physics == "mujoco"


def test_reach_without_its_robot_is_never_built_on_a_default_arm():
    with pytest.raises(TaskexpError, match="names the robot"):
        get_group_env("reach")
    with pytest.raises(TaskexpError, match="names the robot"):
        env_kwargs("reach")
    assert get_group_env(PANDA) is not None and env_kwargs(PANDA)["robot"] == "panda"


def test_the_batched_policy_gets_the_arms_chain_and_its_jacobian():
    """``task_kinematics`` uses ``ChainJacobian(robot.chain)`` of the group environment's robot (the arm's
    :class:`UrdfRobot`): equal to the URDF kinematics' Jacobian on the Panda and the iiwa."""
    from taskexp.kinematics.batch_last import ChainJacobian
    from taskexp.robots.profile import arm_profile
    from taskexp.robots.urdf import UrdfRobot
    from taskexp.trainers.batched.heads import task_kinematics

    for robot_name in ("panda", "kuka-iiwa"):
        robot = arm_profile(robot_name).robot()
        assert isinstance(robot, UrdfRobot) and robot.m == 3
        jacobian, _, _ = task_kinematics(robot)
        assert isinstance(jacobian, ChainJacobian)
        q = robot.sample_configurations(np.random.default_rng(0), 50, 1.0)
        assert np.allclose(jacobian(torch.from_numpy(q)).numpy(), robot.jacobian(q), atol=1e-12), robot_name


# ---- the group environment ------------------------------------------------------------------------------


def _towards_goal(robot, q: np.ndarray, goals: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """A resolved-rate step towards each copy's goal (reaches it: the rewards are not all zero)."""
    position, jacobian = robot.fk_and_jacobian(q)
    velocity = (np.linalg.pinv(jacobian) @ (3.0 * (goals - position))[..., None])[..., 0]
    return np.clip(velocity, -limits, limits).astype(np.float32)


def test_the_group_env_of_reach_is_the_per_seed_make_vec_env_copies():
    seeds, copies, steps = [3, 8], 2, 120
    group = get_group_env(PANDA)(seeds, copies)
    alone = [make_vec_env(PANDA, copies, seed) for seed in seeds]
    try:
        robot, limits = group.get_attr("robot")[0], group.action_space.high.astype(float)
        assert robot.name == "panda" and robot.n == 7
        obs = group.reset()
        single = [env.reset() for env in alone]
        assert np.array_equal(obs, np.concatenate(single))
        goals = np.array(group.get_attr("goal"))
        assert np.array_equal(goals, np.concatenate([np.array(env.get_attr("goal")) for env in alone]))
        assert not np.array_equal(goals[0], goals[copies])  # the agents face their own trials
        rewards_seen = 0.0
        rng = np.random.default_rng(0)
        for _ in range(steps):
            actions = _towards_goal(robot, obs.astype(float), goals, limits)
            actions += rng.normal(0.0, 0.05, actions.shape).astype(np.float32)
            obs, rewards, dones, infos = group.step(actions)
            for index, env in enumerate(alone):
                part = slice(index * copies, (index + 1) * copies)
                obs_s, rewards_s, dones_s, infos_s = env.step(actions[part])
                assert np.array_equal(obs[part], obs_s) and np.array_equal(rewards[part], rewards_s)
                assert np.array_equal(dones[part], dones_s)
                assert [info["distance"] for info in infos[part]] == [info["distance"] for info in infos_s]
            rewards_seen += float(rewards.sum())
        assert rewards_seen > 0  # the comparison covered rewarded steps
    finally:
        group.close()
        for env in alone:
            env.close()


# ---- training -----------------------------------------------------------------------------------------


@pytest.mark.slow
def test_taskexp_train_runs_reach_batched_and_stores_its_rows(cli, tmp_path):
    """The CLI (one full-size update of 10 copies and three evaluations of 10 episodes: 20-25 s loaded)."""
    from taskexp.storage import Database

    database = tmp_path / "runs.sqlite"
    code, out, err = cli("train", "--env", "reach", "--robot", "panda", "--method", "ppo",  # (batched by default)
                         "--steps", "1000", "--no-save-policy", "--db", str(database))
    assert code in (0, None), err
    assert "deterministic: success=" in out
    ((job, result),) = Database(str(database), create=False).latest_results("train", "summary", env="reach")
    assert job.config["trainer"] == "batched" and job.config["robot"] == "panda" and job.config["method"] == "ppo"
    assert result.data["trainer"] == "batched" and result.data["group_size"] == 1 and result.data["steps"] == 5000


@pytest.mark.parametrize("method", ["taas", "ppo"])
def test_a_short_batched_run_on_the_panda_trains_and_stores_its_rows_and_policy(tmp_path, method):
    """As ``taskexp train --env reach --robot panda --method taas --nsr 50 --trainer batched`` (or ``ppo``) stores
    a run (small updates, to stay short), the final policy included; the second time it is reused."""
    from taskexp.jobs.cached import run_cached
    from taskexp.jobs.executor import run_job
    from taskexp.storage import Database

    config = small_config(method, 4, steps=2000).to_config()
    database = Database(str(tmp_path / "runs.sqlite"))
    rows, reused = run_cached(database, config, lambda: run_job(config), seed=4)
    kinds = [kind for kind, _ in rows]
    assert not reused and kinds.count("eval") == 2 and "curve" in kinds and "policy" in kinds, kinds
    summary = dict(rows)["summary"]
    assert summary["trainer"] == "batched" and summary["steps"] == 2000
    ((job, result),) = database.latest_results("train", "eval", env="reach", method=method)[-1:]
    assert job.config == config and result.data["mode"] == "deterministic"
    assert run_cached(database, config, lambda: pytest.fail("not reused"), seed=4)[1]


@pytest.mark.parametrize("method", ["rrl", "tsb"])
def test_rrl_and_tsb_run_batched_on_the_panda_when_asked(method):
    from taskexp.trainers.batched import train_group

    rows = [dict(run) for run in train_group([small_config(method, seed, steps=1000) for seed in (0, 1)])]
    assert [run["summary"]["group_size"] for run in rows] == [2, 2]
    assert ("bias" in rows[0]) == (method == "tsb")


def _train(configs: list[RunConfig], place: int, updates: int) -> dict[str, Any]:
    group = BatchedPPO(configs)
    trace: dict[str, Any] = {"rewards": [], "statistics": [], "parameters": []}
    for _ in range(updates):
        rollout = group.collect_rollout()
        statistics = group.train(rollout, statistics=True)
        assert statistics is not None
        trace["rewards"].append(rollout.env_rewards[:, place].copy())
        trace["statistics"].append({name: float(value).hex() for name, value in statistics[place].items()})
        trace["parameters"].append({name: tensor.detach().clone()
                                    for name, tensor in group.policy.sb3_state_dict(place).items()})
    trace["adam"] = [group.optimizer.state[parameter][name][place].clone()
                     for parameter in group.policy.parameters() for name in ("exp_avg", "exp_avg_sq")]
    group.close()
    return trace


def _bits(tensor: torch.Tensor) -> torch.Tensor:
    return tensor.contiguous().view({torch.float32: torch.int32, torch.float64: torch.int64}[tensor.dtype])


@pytest.mark.parametrize("method", ["ppo", "taas"])
def test_a_panda_seed_trains_bit_for_bit_alone_and_in_a_group_of_two(method):
    target, updates = small_config(method, 0), 2
    alone = _train([target], 0, updates)
    grouped = _train([small_config(method, 5, std=0.5, nsr=20.0), target], 1, updates)
    for update in range(updates):
        assert np.array_equal(alone["rewards"][update], grouped["rewards"][update]), update
        assert alone["statistics"][update] == grouped["statistics"][update], update
        for name, tensor in alone["parameters"][update].items():
            assert torch.equal(_bits(tensor), _bits(grouped["parameters"][update][name])), (name, update)
    for ours, theirs in zip(alone["adam"], grouped["adam"], strict=True):
        assert torch.equal(_bits(ours), _bits(theirs))
    weights = "action_net.weight"
    assert not torch.equal(alone["parameters"][0][weights], alone["parameters"][-1][weights])  # it learnt


@pytest.mark.slow
def test_a_short_batched_run_on_the_iiwa_in_mujoco_trains():
    from taskexp.trainers.batched import train_group

    configs = [small_config("taas", seed, robot="kuka-iiwa", physics="mujoco", steps=1000) for seed in (0, 1)]
    rows = train_group(configs)
    assert [dict(run)["summary"]["group_size"] for run in rows] == [2, 2]
    assert all(dict(run)["eval"]["episodes"] == 2 for run in rows)


@pytest.mark.slow
def test_taskexp_sweep_trains_the_seeds_of_a_reach_cell_as_one_group(cli, tmp_path):
    from taskexp.storage import Database

    database = str(tmp_path / "runs.sqlite")
    code, out, err = cli("sweep", "--env", "reach", "--robot", "panda", "--method", "ppo", "--std", "1", "--seeds", "2",
                         "--steps", "1000", "--workers", "1", "--db", database)
    assert code in (0, None), (out, err)
    summaries = Database(database, create=False).latest_results("train", "summary", env="reach")
    assert sorted(job.seed for job, _ in summaries) == [0, 1]
    assert [(result.data["trainer"], result.data["group_size"]) for _, result in summaries] == [("batched", 2)] * 2


# ---- who trains together -----------------------------------------------------------------------------------


def _jobs(configs: list[RunConfig]) -> list[tuple[int, dict]]:
    return [(index, config.to_config()) for index, config in enumerate(configs)]


def test_the_seeds_of_a_reach_cell_share_a_group_and_two_arms_never_do(tmp_path):
    import shutil

    from taskexp.robots.urdf import pybullet_data_urdf

    folder = tmp_path / "kuka"
    shutil.copytree(pybullet_data_urdf("kuka_iiwa/model.urdf").parent, folder)
    urdf = str(folder / "model.urdf")
    cell = [small_config("taas", seed) for seed in range(3)]
    arms = [small_config("taas", 0, robot="kuka-iiwa"), small_config("taas", 1, robot="kuka-iiwa", physics="mujoco"),
            small_config("taas", 0, robot="tiago"), small_config("taas", 0, robot=urdf),
            small_config("taas", 0, ee_link="panda_hand")]
    # a sweep's cell of three seeds: one batched group (one worker), or cut for two workers
    assert [len(task) for task in plan_tasks(_jobs(cell), workers=1)] == [3]
    assert [len(task) for task in plan_groups(_jobs(cell), workers=2)] == [2, 1]
    # the Panda's cap: 4 agents a group
    assert [len(group) for group in plan_groups(_jobs([small_config("ppo", s) for s in range(9)]), workers=1)] \
        == [3, 3, 3]
    groups = plan_groups(_jobs(cell + arms), workers=1)
    arm_of = {index: (config["robot"], config.get("ee_link"), config.get("physics"))
              for index, config in _jobs(cell + arms)}
    for group in groups:
        assert len({arm_of[index] for index, _ in group}) == 1, group
    assert sorted(len(group) for group in groups) == [1, 1, 1, 1, 1, 3]
    assert len({group_key(config.to_config()) for config in arms + cell[:1]}) == len(arms) + 1
    for other in arms:
        with pytest.raises(TaskexpError, match="must agree"):
            check_group([cell[0], other])
    check_group(cell)
