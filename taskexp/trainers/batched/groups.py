"""Who trains together: group keys, group planning and the check of a group (docs/batched.md § Groups).

Runs share a group when everything but seed, Std, NSR and β (colored) is equal and their parameters have the same
shapes: TAAS runs at 100 % NSR (no null-space standard deviation) form groups of their own. Std and NSR
only set each agent's initial log standard deviations, β the spectrum of its colored noise (drawn per agent).
Group size: at most :attr:`EnvSpec.group_size` agents (planar 25: one core saturates at about that size; TIAGo:
capped by the PyBullet worlds' memory).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np

from taskexp.agents.config import RunConfig
from taskexp.envs import env_id, get_env_spec
from taskexp.errors import TaskexpError
from taskexp.trainers.batched.envs import get_group_env

#: Most agents per group unless :attr:`EnvSpec.group_size` says otherwise: planar throughput saturates one
#: core at about S = 25 (docs/batched.md).
GROUP_SIZE = 25

# Most agents per group by environment: :attr:`EnvSpec.group_size` (docs/batched.md). A TIAGo copy is a
# PyBullet world of ~29 MiB (:data:`PYBULLET_WORLD_MIB`); an agent holds its E training copies (reach 10,
# shelf 20) and, for the shelf, 10 evaluation copies: about 0.29 / 0.86 GiB per agent, so a group stays
# within ~3.5 GiB (reach 10 agents: 2.8 GiB; shelf 4: 3.4 GiB). Throughput hardly grows beyond
# that (the PyBullet steps dominate).

#: Resident memory of one PyBullet world (a DIRECT client alone takes 28 MiB; measured, docs/batched.md).
PYBULLET_WORLD_MIB = 29

#: Config fields that may differ inside a group (they set only an agent's trial, initial stds and, ``colored``,
#: its noise's spectral exponent β; absent from every other method's configuration, so their keys are unchanged).
PER_AGENT_FIELDS = ("seed", "std", "nsr", "beta")


def group_key(config: dict) -> str | None:
    """What runs of one group share: the stored configuration without seed, Std, NSR and β, plus
    whether TAAS has a null-space standard deviation (NSR < 100 %); ``None`` for a job the
    batched trainer does not run (another trainer or kind). The configuration holds the env, physics and, for
    ``reach``, ``robot``, ``ee_link`` and a URDF's ``robot_sha256``: runs of two arms never share a group."""
    if config.get("kind") != "train" or config.get("trainer") != "batched":
        return None
    shared = {name: value for name, value in config.items() if name not in PER_AGENT_FIELDS}
    shared["null_std"] = config.get("nsr") is not None and config["nsr"] < 100
    return json.dumps(shared, sort_keys=True)


def plan_groups(todo: Sequence[tuple[int, dict]], workers: int = 2,
                max_size: int | None = None) -> list[list[tuple[int, dict]]]:
    """Split pending jobs ``(job id, stored config)`` into groups the batched trainer runs together.

    Jobs of one :func:`group_key` are cut, in their order, into as few groups of at most
    ``max_size`` (default: the environment's :attr:`EnvSpec.group_size`) as possible, of nearly equal
    size; when that makes fewer groups than a multiple of ``workers``, the largest groups are
    split further (while they have more than one job), so all workers stay busy to the end. Jobs
    the batched trainer does not run come back as groups of one. Groups are returned largest
    first (longest first: the sweep's tail stays short).

    :param workers: worker processes that run groups side by side.
    :param max_size: most jobs per group, for every environment.
    """
    if workers < 1 or (max_size is not None and max_size < 1):
        raise TaskexpError(f"plan_groups needs workers >= 1 and max_size >= 1, got {workers}, {max_size}")
    by_key: dict[str, list[tuple[int, dict]]] = {}
    singles: list[list[tuple[int, dict]]] = []
    for job in todo:
        key = group_key(job[1])
        if key is None:
            singles.append([job])
        else:
            by_key.setdefault(key, []).append(job)
    counts = {key: math.ceil(len(jobs) / (max_size or group_size(config_env_id(jobs[0][1]))))
              for key, jobs in by_key.items()}
    jobs_total = sum(len(jobs) for jobs in by_key.values())
    target = min(jobs_total, math.ceil(sum(counts.values()) / workers) * workers)
    while sum(counts.values()) < target:
        key = max((k for k in counts if counts[k] < len(by_key[k])), key=lambda k: len(by_key[k]) / counts[k])
        counts[key] += 1
    groups = [chunk for key, jobs in by_key.items() for chunk in _even_chunks(jobs, counts[key])]
    return sorted(groups + singles, key=len, reverse=True)


def group_size(env: str) -> int:
    """Most agents per group for ``env`` (its :attr:`EnvSpec.group_size`, else :data:`GROUP_SIZE`; an arm's
    ``reach``: of its env id, ``reach[panda]``)."""
    return get_env_spec(env).group_size or GROUP_SIZE


def config_env_id(config: dict) -> str:
    """The env id of a stored configuration (:attr:`RunConfig.env_id`: ``reach[panda]`` for a run with a robot)."""
    robot, ee_link = config.get("robot"), config.get("ee_link")
    return config["env"] if robot is None else env_id(config["env"], robot, ee_link)


def _even_chunks(items: list, count: int) -> list[list]:
    """``items`` in order, cut into ``count`` consecutive chunks whose sizes differ by at most one."""
    size, extra = divmod(len(items), count)
    bounds = np.cumsum([0, *(size + (i < extra) for i in range(count))])
    return [items[bounds[i]:bounds[i + 1]] for i in range(count)]


def check_group(configs: Sequence[RunConfig]) -> None:
    """Raise :class:`TaskexpError` unless ``configs`` can train as one group."""
    if not configs:
        raise TaskexpError("a batched group needs at least one run")
    keys = {group_key(config.to_config()) for config in configs}
    if None in keys:
        raise TaskexpError("the batched trainer runs only configurations with trainer 'batched'")
    if len(keys) > 1:
        raise TaskexpError("runs of one batched group must agree in everything but seed, std, nsr and beta "
                           "(and have a null-space std all or none)")
    if get_group_env(configs[0].env_id) is None:
        raise TaskexpError(f"the batched trainer has no multi-trial vector environment for {configs[0].env_id}")
