"""Throughput of planar reaching: single env vs. SB3 DummyVecEnv vs. the native PlanarReachVecEnv.

Counts environment transitions per second (a vectorized step of N copies is N transitions),
with random actions drawn before timing so only the environments are measured. Run::

    .venv/bin/python benchmarks/bench_planar_env.py [--transitions 60000] [--num-envs 10]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

import taskexp  # noqa: F401  (registers taskexp/PlanarReach-v0)
from taskexp.envs.planar import PlanarReachEnv
from taskexp.envs.planar_vec import make_planar_vec_env

HORIZON = 300


def random_actions(count: int, num_envs: int, seed: int = 0) -> np.ndarray:
    """``(count, num_envs, 4)`` float32 velocities uniform in ``[-π, π]``."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, size=(count, num_envs, 4)).astype(np.float32)


def single_env_rate(transitions: int) -> float:
    """Raw PlanarReachEnv in a Python loop, reset every 300 steps like the time limit would."""
    env = PlanarReachEnv()
    env.reset(seed=0)
    actions = random_actions(transitions, 1)[:, 0]
    start = time.perf_counter()
    for t, action in enumerate(actions, start=1):
        env.step(action)
        if t % HORIZON == 0:
            env.reset()
    return transitions / (time.perf_counter() - start)


def vec_env_rate(vec_env, transitions: int) -> float:
    """Transitions per second of an SB3 VecEnv (auto-reset included)."""
    vec_env.reset()
    actions = random_actions(transitions // vec_env.num_envs, vec_env.num_envs)
    start = time.perf_counter()
    for action in actions:
        vec_env.step(action)
    return len(actions) * vec_env.num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=60_000, help="transitions per measurement")
    parser.add_argument("--num-envs", type=int, default=10, help="copies in the vectorized environments")
    args = parser.parse_args()

    dummy = DummyVecEnv([lambda: gym.make("taskexp/PlanarReach-v0") for _ in range(args.num_envs)])
    dummy.seed(0)
    rates = {
        "PlanarReachEnv (single, python loop)": single_env_rate(args.transitions),
        f"DummyVecEnv({args.num_envs} x gym.make)": vec_env_rate(dummy, args.transitions),
        f"PlanarReachVecEnv({args.num_envs})": vec_env_rate(make_planar_vec_env(args.num_envs, 0), args.transitions),
        "PlanarReachVecEnv(100)": vec_env_rate(make_planar_vec_env(100, 0), 10 * args.transitions),
    }
    single = rates["PlanarReachEnv (single, python loop)"]
    dummy_rate = rates[f"DummyVecEnv({args.num_envs} x gym.make)"]
    print(f"{'environment':40s} {'transitions/s':>14s} {'x single':>9s} {'x dummy':>8s}")
    for name, rate in rates.items():
        print(f"{name:40s} {rate:14,.0f} {rate / single:9.2f} {rate / dummy_rate:8.2f}")


if __name__ == "__main__":
    main()
