"""Vectorised training and evaluation environments with the thesis' trial semantics.

In the reaching tasks a *trial* (one seed) is one goal and one initial configuration, drawn
once (Tables A.7, A.9): all episodes of a run — the ``episodes_per_update`` copies of every
rollout and the evaluation episodes — share that trial, so every copy is built from the
same trial seed. In the shelf task goal and start are drawn anew every episode (Table
A.11), so copy ``i`` gets its own seed ``episode_seed + i``.

Planar reaching uses the natively vectorised :class:`PlanarReachVecEnv`; the PyBullet tasks
run their copies in a ``DummyVecEnv`` (one PyBullet client each).
"""

from __future__ import annotations

from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from taskexp.envs import get_env_spec


def make_vec_env(env: str, num_envs: int, seed: int, episode_seed: int | None = None) -> VecEnv:
    """``num_envs`` lock-step copies of ``env`` for the trial ``seed``.

    :param seed: the trial seed (goal and start of the reaching tasks).
    :param episode_seed: first per-copy seed of tasks with a new goal every episode
        (shelf); defaults to ``seed``.
    """
    name = get_env_spec(env).name
    if name == "planar-reach":
        from taskexp.envs.planar import PlanarReachEnv
        from taskexp.envs.planar_vec import PlanarReachVecEnv

        _, info = PlanarReachEnv().reset(seed=seed)
        return PlanarReachVecEnv(num_envs, fixed_goal=info["goal"], fixed_q0=info["q"], seed=seed)
    spec = get_env_spec(name)
    per_copy_seeds = ([seed] * num_envs if name != "tiago-shelf"
                      else [(episode_seed if episode_seed is not None else seed) + i for i in range(num_envs)])
    return DummyVecEnv([_seeded_factory(spec.gym_id, copy_seed) for copy_seed in per_copy_seeds])


def _seeded_factory(gym_id: str, seed: int):
    def build():
        import gymnasium

        env = gymnasium.make(gym_id)
        env.reset(seed=seed)  # later resets without a seed keep the trial (reach) or continue the stream (shelf)
        return env

    return build
