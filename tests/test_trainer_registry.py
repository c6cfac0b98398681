"""The trainer registry (issue 18): every choice of trainer — checks, default, sweep tasks, running — goes
through :mod:`taskexp.trainers.registry`."""

from __future__ import annotations

from dataclasses import replace

import pytest

from taskexp.agents.config import RunConfig
from taskexp.envs import ENVIRONMENTS, get_env_spec
from taskexp.errors import ConfigError, TaskexpError
from taskexp.jobs.sweep import plan_tasks
from taskexp.methods import METHODS, get_method
from taskexp.methods.base import Method
from taskexp.trainers import BATCHED_ENVS, train
from taskexp.trainers.registry import BATCHED, SB3, TRAINERS, default_trainer, get_trainer, task_trainer


class Headless(Method):
    """A method the batched trainer has no action distribution for (the base class declares none)."""

    name = "headless"
    label = "Headless"
    help = "SB3's Gaussian, no batched head"


def test_the_batched_trainer_supports_methods_with_a_head_on_environments_with_a_group_size():
    for env, spec in ENVIRONMENTS.items():
        for name, method in METHODS.items():
            expected = method.batched_head is not None and spec.group_size is not None
            assert BATCHED.supports(spec, method) is expected, (env, name)
            assert SB3.supports(spec, method)
            assert default_trainer(env, name) == ("batched" if expected and method.batched_default else "sb3")
    assert set(BATCHED.envs()) == set(BATCHED_ENVS)
    assert BATCHED.methods() == ("ppo", "taas", "rrl", "tsb", "colored", "gsde")
    # the batched trainer runs RRL and TSB, but their stored runs are SB3's: SB3 stays their default
    assert BATCHED.default_methods() == ("ppo", "taas") and default_trainer("tiago-shelf", "rrl") == "sb3"
    assert default_trainer("tiago-shelf-v1", "tsb") == "sb3"
    without_groups = replace(get_env_spec("reach"), group_size=None)  # (every environment has a group size now)
    assert BATCHED.why_not(without_groups, get_method("ppo")).startswith(
        "the batched trainer runs only on planar-reach, ")
    headless = Headless()  # every registered method has a batched head now: one without is made up here
    assert BATCHED.why_not(get_env_spec("planar-reach"), headless) == \
        "the batched trainer cannot run method headless (it runs with: ppo, taas, rrl, tsb, colored, gsde)"


def test_run_configurations_check_their_trainer_through_the_registry():
    assert RunConfig("planar-reach", "ppo", 1.0, 0, 3000).trainer == "batched"
    assert RunConfig("planar-reach", "colored", 1.0, 0, 3000).trainer == "sb3"
    with pytest.raises(ConfigError, match="trainer must be one of sb3, batched, got 'jax'"):
        RunConfig("planar-reach", "ppo", 1.0, 0, 3000, trainer="jax")
    assert RunConfig("planar-reach", "gsde", 1.0, 0, 3000).trainer == "sb3"  # its stored runs are SB3's
    assert RunConfig("planar-reach", "gsde", 1.0, 0, 3000, trainer="batched").trainer == "batched"
    assert RunConfig("tiago-shelf", "rrl", 1.0, 0, 3000).trainer == "sb3"
    assert RunConfig("tiago-shelf", "rrl", 1.0, 0, 3000, trainer="batched").trainer == "batched"
    with pytest.raises(TaskexpError, match="rewarded-updates runs only with the sb3 trainer"):
        RunConfig("planar-reach", "ppo", 1.0, 0, 3000, advantage_normalisation="rewarded-updates")
    assert RunConfig("planar-reach", "ppo", 1.0, 0, 3000, trainer="batched",
                     advantage_normalisation="minibatch").advantage_normalisation is None
    with pytest.raises(ConfigError):
        get_trainer(None)


def _job(job_id: int, trainer: str, seed: int) -> tuple[int, dict]:
    return job_id, RunConfig("planar-reach", "ppo", 1.0, seed, 3000, trainer=trainer).to_config()


def test_sweep_tasks_are_each_trainers_plan_largest_first_else_in_plan_order():
    calls = [(100 + i, {"kind": "call", "target": "jobs_helpers:succeed", "x": i}) for i in range(2)]
    todo = [calls[0], _job(1, "sb3", 0), _job(2, "batched", 0), _job(3, "batched", 1), calls[1], _job(4, "sb3", 1)]
    tasks = plan_tasks(todo, workers=1)
    assert [[job_id for job_id, _ in task] for task in tasks] == [[2, 3], [100], [1], [101], [4]]
    alone = [calls[0], _job(1, "sb3", 0), calls[1]]
    assert plan_tasks(alone, workers=2) == [[job] for job in alone]


def test_a_task_goes_to_the_trainer_its_jobs_name():
    assert task_trainer([{"trainer": "sb3"}]) is SB3
    assert task_trainer([{"trainer": "batched"}, {"trainer": "batched"}]) is BATCHED
    assert task_trainer([{}]) is SB3  # a schema-1 configuration: an SB3 run
    with pytest.raises(TaskexpError, match="cannot run as one task"):
        task_trainer([{"trainer": "sb3"}, {"trainer": "batched"}])
    with pytest.raises(TaskexpError, match="the sb3 trainer runs one run per task, not 2"):
        SB3.run([RunConfig("planar-reach", "ppo", 1.0, seed, 3000, trainer="sb3") for seed in range(2)])


def test_train_dispatches_to_the_entry_point_of_the_run_s_trainer(monkeypatch):
    import taskexp.trainers.batched as batched
    import taskexp.trainers.sb3 as sb3

    calls = []
    monkeypatch.setattr(sb3, "train", lambda config, progress, **kw: calls.append(("sb3", config.seed, kw)) or [])
    monkeypatch.setattr(batched, "train_group",
                        lambda configs, progress, **kw: calls.append(("batched", len(configs), kw)) or [[]])
    train(RunConfig("planar-reach", "ppo", 1.0, 7, 3000, trainer="sb3"), save_policy=True)
    train(RunConfig("planar-reach", "ppo", 1.0, 7, 3000), tensorboard="tb")
    assert calls == [("sb3", 7, {"save_policy": True, "tensorboard": None}),
                     ("batched", 1, {"save_policy": False, "tensorboard": "tb"})]
    assert set(TRAINERS) == {"sb3", "batched"}
