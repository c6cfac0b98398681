"""Training throughput: stock SB3 PPO on a plain single environment vs. our PPO and TAAS agents.

All three train with identical hyperparameters (Table A.8: 10 episodes of 300 steps per
update, 10 epochs, minibatch 300, 64 hidden ReLU units) for the same number of steps on
one torch thread:

1. **stock**: ``stable_baselines3.PPO("MlpPolicy")`` on ``DummyVecEnv([PlainPlanarReach])``,
   a straightforward single-environment Gymnasium implementation written below (one
   environment, ``n_steps = 3000``, i.e. the same 10 episodes per update);
2. **ours, PPO**: ``PPO(UniformInitPolicy)`` on the natively vectorised ``PlanarReachVecEnv``
   (10 lock-step copies, ``n_steps = 300``);
3. **ours, TAAS**: ``PPO(TAASPolicy)`` (NSR 50 %, p = 0) on the same vectorised environment.

Prints environment steps per second and the ratios. Targets: ours ≥ 1.5× stock, TAAS at
most 1.3× the cost of our PPO. Run::

    .venv/bin/python benchmarks/bench_training.py [--steps 60000]
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from taskexp.agents.environments import make_vec_env
from taskexp.taas.policy import TAASPolicy, UniformInitPolicy

HORIZON, EPISODES, LINKS = 300, 10, 4
HYPERPARAMETERS = dict(learning_rate=3e-4, batch_size=300, n_epochs=10, gamma=0.99, gae_lambda=0.98, clip_range=0.2,
                       ent_coef=0.0, device="cpu", verbose=0)


class PlainPlanarReach(gym.Env):
    """Planar reaching written the plain way: one arm, per-step numpy, Python scalars."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2 * LINKS,), np.float32)
        self.action_space = gym.spaces.Box(-math.pi, math.pi, (LINKS,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.q = self.np_random.uniform(-math.pi, math.pi, LINKS)
        radius, angle = 4 * math.sqrt(self.np_random.uniform()), self.np_random.uniform(-math.pi, math.pi)
        self.goal = np.array([radius * math.cos(angle), radius * math.sin(angle)])
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        return np.concatenate([np.sin(self.q), np.cos(self.q)]).astype(np.float32)

    def step(self, action):
        self.q = self.q + 0.1 * np.clip(action, -math.pi, math.pi)
        angles = np.cumsum(self.q)
        ee = np.array([np.cos(angles).sum(), np.sin(angles).sum()])
        reward = float(np.linalg.norm(ee - self.goal) <= 0.5)
        self.t += 1
        return self._obs(), reward, False, self.t >= HORIZON, {}


def throughput(model: PPO, steps: int) -> float:
    model.learn(total_timesteps=HORIZON * EPISODES)  # warm-up: one update
    start = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60_000, help="timed training steps per agent")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)

    stock = PPO("MlpPolicy", DummyVecEnv([PlainPlanarReach]), n_steps=HORIZON * EPISODES, seed=0,
                policy_kwargs=dict(net, log_std_init=0.0), **HYPERPARAMETERS)
    ours = PPO(UniformInitPolicy, make_vec_env("planar-reach", EPISODES, seed=0), n_steps=HORIZON,
               policy_kwargs=dict(net, std=1.0), **HYPERPARAMETERS)
    taas = PPO(TAASPolicy, make_vec_env("planar-reach", EPISODES, seed=0), n_steps=HORIZON,
               policy_kwargs=dict(net, std=1.0, robot="planar4", observation="sincos", nsr=50.0, power=0.0),
               **HYPERPARAMETERS)
    rates = {name: throughput(model, args.steps) for name, model in
             (("stock SB3 PPO + DummyVecEnv(plain env)", stock), ("ours: PPO + PlanarReachVecEnv", ours),
              ("ours: TAAS (NSR 50 %) + PlanarReachVecEnv", taas))}
    for name, rate in rates.items():
        print(f"{name:<44} {rate:8,.0f} env steps/s")
    stock_rate, ours_rate, taas_rate = rates.values()
    print(f"ours PPO / stock           {ours_rate / stock_rate:5.2f}x   (target >= 1.5x)")
    print(f"TAAS cost / our PPO cost   {ours_rate / taas_rate:5.2f}x   (target <= 1.3x)")
    print(f"ours TAAS / stock          {taas_rate / stock_rate:5.2f}x")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
