"""Vectorised training and evaluation environments with the thesis' trial semantics.

In the reaching tasks a *trial* (one seed) is one goal and one initial configuration, drawn
once (Tables A.7, A.9): all episodes of a run — the ``episodes_per_update`` copies of every
rollout and the evaluation episodes — share that trial, so every copy is built from the
same trial seed. In the shelf task goal and start are drawn anew every episode (Table
A.11), so copy ``i`` gets its own seed ``episode_seed + i``.

Every task has a natively vectorised environment: planar reaching
:class:`~taskexp.envs.planar_vec.PlanarReachVecEnv`, the PyBullet tasks
:class:`~taskexp.envs.tiago.vec.TiagoVecEnv` (one PyBullet world per copy, stepped as a
batch). Other registered environments would run their copies in a ``DummyVecEnv``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence

from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from taskexp.envs import TIAGO_VEC_ENV, check_physics, get_env_spec, split_env_id
from taskexp.errors import TaskexpError


def make_vec_env(env: str, num_envs: int, seed: int, episode_seed: int | None = None,
                 physics: str | None = None) -> VecEnv:
    """``num_envs`` lock-step copies of ``env`` for the trial ``seed``.

    The environment's native vector environment (:attr:`EnvSpec.vec_env`) where it has one,
    else the single environments in a ``DummyVecEnv``.

    :param seed: the trial seed (goal and start of the reaching tasks).
    :param episode_seed: first per-copy seed of tasks with a new goal every episode
        (shelf); defaults to ``seed``.
    :param physics: the run's physics engine (:attr:`RunConfig.physics`: ``None`` the environment's
        default), passed to the environment's constructor (:func:`env_kwargs`).
    """
    spec = get_env_spec(env)
    physics = check_physics(env, physics)
    if spec.vec_env is not None:
        module, _, function = spec.vec_env.partition(":")
        factory = getattr(importlib.import_module(module), function)
        extra = {"physics": physics} if physics is not None else {}  # only the TIAGo factories take it
        return factory(env, num_envs, seed, episode_seed, **extra)
    return DummyVecEnv([_seeded_factory(spec.gym_id, copy_seed, env_kwargs(env, physics))
                        for copy_seed in copy_seeds(env, num_envs, seed, episode_seed)])


def env_kwargs(env: str, physics: str | None = None) -> dict:
    """Constructor keywords of ``env`` (:attr:`EnvSpec.kwargs`) for a run on ``physics`` (``None``: the
    default engine, no keyword; else checked by :func:`~taskexp.envs.check_physics`). An environment that takes a
    robot is refused without one (``reach``: its env id ``reach[panda]`` names it)."""
    spec = get_env_spec(env)
    if spec.robots and split_env_id(env)[1] is None:  # (its class would build a default arm, silently)
        raise TaskexpError(f"env {env} is built from a run's env id, which names the robot ({env}[panda]: "
                           "RunConfig.env_id, taskexp.envs.env_id)")
    physics = check_physics(env, physics)
    return {**spec.kwargs, **({"physics": physics} if physics is not None else {})}


def copy_seeds(env: str, num_envs: int, seed: int, episode_seed: int | None = None) -> list[int]:
    """The seed each copy of ``make_vec_env(env, num_envs, seed, episode_seed)`` is reset with once:
    the trial seed for every copy of a reaching task, ``episode_seed + i`` (default ``seed + i``)
    for copy ``i`` of a task with a new goal every episode (shelf)."""
    if not get_env_spec(env).new_goal_each_episode:
        return [seed] * num_envs
    first = seed if episode_seed is None else episode_seed
    return [first + i for i in range(num_envs)]


def make_group_vec_env(env: str, seeds: Sequence[int], num_envs: int,
                       episode_seeds: Sequence[int | None] | None = None, physics: str | None = None) -> VecEnv:
    """The copies of several runs side by side in one vector environment (the batched trainer's).

    Copies ``s·num_envs … (s+1)·num_envs − 1`` are exactly those of
    ``make_vec_env(env, num_envs, seeds[s], episode_seeds[s])``: every copy is reset once with its
    own :func:`copy_seeds` and evolves independently of the others. For the TIAGo tasks (one
    :class:`~taskexp.envs.tiago.vec.TiagoVecEnv` of independently seeded copies) and environments
    without a native vector environment; planar reaching has its own multi-trial builder in
    :mod:`taskexp.trainers.batched`.

    :param episode_seeds: per run, as ``make_vec_env``'s ``episode_seed`` (default ``None`` for all).
    :param physics: as ``make_vec_env``'s.
    """
    episode_seeds = [None] * len(seeds) if episode_seeds is None else list(episode_seeds)
    if len(episode_seeds) != len(seeds):
        raise TaskexpError(f"make_group_vec_env needs one episode seed per run, got {len(episode_seeds)} "
                           f"for {len(seeds)} runs")
    per_copy = [copy_seed for seed, episode_seed in zip(seeds, episode_seeds, strict=True)
                for copy_seed in copy_seeds(env, num_envs, seed, episode_seed)]
    spec = get_env_spec(env)
    if spec.vec_env is None:
        kwargs = env_kwargs(env, physics)
        return DummyVecEnv([_seeded_factory(spec.gym_id, copy_seed, kwargs) for copy_seed in per_copy])
    if spec.vec_env != TIAGO_VEC_ENV:
        raise TaskexpError(f"{env} has no vector environment of independently seeded copies")
    return tiago_copies(env, per_copy, physics)


def planar_vec_env(env: str, num_envs: int, seed: int, episode_seed: int | None = None) -> VecEnv:
    """Planar reaching copies that all face the trial of ``seed`` (:class:`PlanarReachVecEnv`)."""
    from taskexp.envs.planar import PlanarReachEnv
    from taskexp.envs.planar_vec import PlanarReachVecEnv

    _, info = PlanarReachEnv().reset(seed=seed)
    return PlanarReachVecEnv(num_envs, fixed_goal=info["goal"], fixed_q0=info["q"], seed=seed)


def tiago_task_vec_env(env: str, num_envs: int, seed: int, episode_seed: int | None = None,
                       physics: str | None = None) -> VecEnv:
    """Copies of a TIAGo task (:func:`copy_seeds`): reaching copies all face the trial of ``seed``
    (``episode_seed`` is unused); shelf copy ``i`` is seeded ``episode_seed + i`` (default ``seed + i``)."""
    return tiago_copies(env, copy_seeds(env, num_envs, seed, episode_seed), physics)


def tiago_copies(env: str, seeds: Sequence[int], physics: str | None = None) -> VecEnv:
    """A :class:`~taskexp.envs.tiago.vec.TiagoVecEnv` of the TIAGo task ``env`` with one copy per
    seed, copy ``i`` reset once with ``seeds[i]`` (then the trial restarts, or the shelf draws
    its next episode, at every reset) on ``physics`` (as ``make_vec_env``'s)."""
    from taskexp.envs.tiago.vec import tiago_vec_env

    spec = get_env_spec(env)
    module, _, name = spec.entry_point.partition(":")
    return tiago_vec_env(getattr(importlib.import_module(module), name), seeds, spec.horizon,
                         **env_kwargs(env, physics))


def _seeded_factory(gym_id: str, seed: int, kwargs: dict | None = None):
    def build():
        import gymnasium

        env = gymnasium.make(gym_id, **(kwargs or {}))
        env.reset(seed=seed)  # later resets without a seed keep the trial (reach) or continue the stream (shelf)
        return env

    return build
