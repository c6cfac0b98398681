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

from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from taskexp.envs import get_env_spec


def make_vec_env(env: str, num_envs: int, seed: int, episode_seed: int | None = None) -> VecEnv:
    """``num_envs`` lock-step copies of ``env`` for the trial ``seed``.

    The environment's native vector environment (:attr:`EnvSpec.vec_env`) where it has one,
    else the single environments in a ``DummyVecEnv``.

    :param seed: the trial seed (goal and start of the reaching tasks).
    :param episode_seed: first per-copy seed of tasks with a new goal every episode
        (shelf); defaults to ``seed``.
    """
    spec = get_env_spec(env)
    if spec.vec_env is not None:
        module, _, function = spec.vec_env.partition(":")
        return getattr(importlib.import_module(module), function)(num_envs, seed, episode_seed)
    first = episode_seed if episode_seed is not None else seed
    per_copy_seeds = [first + i for i in range(num_envs)] if spec.new_goal_each_episode else [seed] * num_envs
    return DummyVecEnv([_seeded_factory(spec.gym_id, copy_seed) for copy_seed in per_copy_seeds])


def planar_vec_env(num_envs: int, seed: int, episode_seed: int | None = None) -> VecEnv:
    """Planar reaching copies that all face the trial of ``seed`` (:class:`PlanarReachVecEnv`)."""
    from taskexp.envs.planar import PlanarReachEnv
    from taskexp.envs.planar_vec import PlanarReachVecEnv

    _, info = PlanarReachEnv().reset(seed=seed)
    return PlanarReachVecEnv(num_envs, fixed_goal=info["goal"], fixed_q0=info["q"], seed=seed)


def tiago_reach_vec_env(num_envs: int, seed: int, episode_seed: int | None = None) -> VecEnv:
    """TIAGo reaching copies that all face the trial of ``seed`` (``episode_seed`` is unused)."""
    from taskexp.envs.tiago.reach import TiagoReachEnv
    from taskexp.envs.tiago.vec import tiago_vec_env

    return tiago_vec_env(TiagoReachEnv, [seed] * num_envs, get_env_spec("tiago-reach").horizon)


def tiago_shelf_vec_env(num_envs: int, seed: int, episode_seed: int | None = None) -> VecEnv:
    """TIAGo shelf copies, copy ``i`` seeded ``episode_seed + i`` (default ``seed + i``)."""
    from taskexp.envs.tiago.shelf import TiagoShelfEnv
    from taskexp.envs.tiago.vec import tiago_vec_env

    first = seed if episode_seed is None else episode_seed
    return tiago_vec_env(TiagoShelfEnv, [first + i for i in range(num_envs)], get_env_spec("tiago-shelf").horizon)


def _seeded_factory(gym_id: str, seed: int):
    def build():
        import gymnasium

        env = gymnasium.make(gym_id)
        env.reset(seed=seed)  # later resets without a seed keep the trial (reach) or continue the stream (shelf)
        return env

    return build
