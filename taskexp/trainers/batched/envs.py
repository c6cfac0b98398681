"""The group's environments: S agents × E copies in one natively vectorised environment.

Agent i's copies are exactly those :func:`taskexp.agents.environments.make_vec_env` builds for agent i's
seed (the run's trial in reaching; in the shelf copy j seeded ``seed + j``, a new goal every episode).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

from taskexp.envs import PLANAR_VEC_ENV, TIAGO_VEC_ENV, get_env_spec, split_env_id
from taskexp.errors import TaskexpError


def _planar_group_env(env: str, seeds: Sequence[int], copies: int, episode_seeds: Sequence[int | None] | None = None,
                      physics: str | None = None):
    """``len(seeds) × copies`` planar copies; agent i's copies face the trial of ``seeds[i]``,
    taken from :func:`~taskexp.agents.environments.make_vec_env` for that seed (``episode_seeds``:
    unused, planar reaching keeps one trial; ``physics``: none, planar reaching is kinematics only)."""
    from taskexp.agents.environments import make_vec_env
    from taskexp.envs import check_physics

    check_physics(env, physics)
    from taskexp.envs.planar_vec import PlanarReachVecEnv

    class QuietPlanarReachVecEnv(PlanarReachVecEnv):
        """Step infos with only what PPO reads (``TimeLimit.truncated``, ``terminal_observation``):
        the full per-copy info dicts are two thirds of a step's time at 250 copies."""

        def _info_dicts(self, configurations, goals, ee_positions, distances, truncated=None):
            if truncated is None:
                return [{} for _ in range(len(configurations))]
            return [{"TimeLimit.truncated": done} for done in truncated.tolist()]

    group = QuietPlanarReachVecEnv(len(seeds) * copies, seed=0)
    group.reset()
    for agent, seed in enumerate(seeds):
        trial = make_vec_env(env, 1, seed=seed)
        trial.reset()
        rows = range(agent * copies, (agent + 1) * copies)
        group.set_attr("goal", trial.get_attr("goal")[0], rows)
        group.set_attr("q0", trial.get_attr("q0")[0], rows)
    group.reset()  # every copy restarts its (new) trial
    return group


def _tiago_group_env(env: str, seeds: Sequence[int], copies: int, episode_seeds: Sequence[int | None] | None = None,
                     physics: str | None = None):
    """``len(seeds) × copies`` TIAGo copies in one :class:`~taskexp.envs.tiago.vec.TiagoVecEnv`; agent i's
    copies are those of ``make_vec_env(env, copies, seeds[i], episode_seeds[i], physics)``
    (:func:`~taskexp.agents.environments.make_group_vec_env`)."""
    from taskexp.agents.environments import make_group_vec_env

    return make_group_vec_env(env, seeds, copies, episode_seeds, physics)


#: Multi-trial vector environments by :attr:`EnvSpec.vec_env`, ``f(env, seeds, copies_per_seed, episode_seeds=None,
#: physics=None)``:
#: agent i's copies seeded as ``make_vec_env(env, copies_per_seed, seeds[i], episode_seeds[i])``.
GROUP_BUILDERS: dict[str, Callable] = {PLANAR_VEC_ENV: _planar_group_env, TIAGO_VEC_ENV: _tiago_group_env}


def get_group_env(name: str, physics: str | None = None) -> Callable | None:
    """The multi-trial vector environment ``f(seeds, copies_per_seed, episode_seeds=None)`` of environment
    ``name`` on ``physics`` (:attr:`RunConfig.physics`), or ``None`` where the batched trainer cannot run it
    (no :attr:`EnvSpec.group_size`). An environment that takes a robot is named by its env id
    (:attr:`RunConfig.env_id`, ``reach[panda]``): ``reach`` alone is refused, never built on a default arm."""
    spec = get_env_spec(name)
    if spec.robots and split_env_id(name)[1] is None:
        raise TaskexpError(f"the batched trainer builds {name}'s group environment from the runs' env id, which "
                           f"names the robot ({name}[panda]: RunConfig.env_id), not from {name!r}")
    builder = GROUP_BUILDERS.get(spec.vec_env or "")
    return None if builder is None or spec.group_size is None else partial(builder, name, physics=physics)
