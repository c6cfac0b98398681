"""Training cost of RRL and TSB beside plain PPO on the TIAGo shelf (thesis §5.3, Table A.12).

All three are built exactly as a run builds them (:func:`taskexp.trainers.sb3.build_model`
on the method's wrapped environment): 20 PyBullet copies in lock-step, one 500-step episode
each per update (10,000 environment steps), 10 epochs of minibatches of 1,000, policy 256 /
value 64 hidden units, one torch thread, the same seed. After one warm-up update per method,
the timed updates run round-robin (PPO, RRL, TSB, PPO, ...) so that load changes on a shared
machine hit every method alike. Prints the time per environment step (rollout and update
together) and the ratios to PPO. Target: RRL and TSB each at most 1.3× plain PPO.

The total also contains the simulation, whose cost depends on what the arm does (contacts:
RRL and TSB drive the arm into the shelf, PPO's untrained policy mostly does not), so the
PyBullet copies' own step time is measured apart (``simulation``) and the rest (policy,
wrapper with the Jacobian controller, buffer, update: ``method``) is compared as well. Run::

    .venv/bin/python benchmarks/bench_methods.py [--updates 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3.common.utils import set_random_seed

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import make_vec_env
from taskexp.methods import get_method
from taskexp.trainers.sb3 import build_model

ENV, METHODS, SEED = "tiago-shelf", ("ppo", "rrl", "tsb"), 0


def build(method: str):
    config = RunConfig(ENV, method, std=1.0, seed=SEED, steps=10**6)
    set_random_seed(SEED)
    env = get_method(method).wrap_env(make_vec_env(ENV, config.hyperparameters.episodes_per_update, seed=SEED), config)
    return build_model(config, env), config.horizon * config.hyperparameters.episodes_per_update


class SimulationClock:
    """Accumulates the wall time of the PyBullet copies' ``step_wait`` (the simulation itself)."""

    def __init__(self, venv):
        self.seconds = 0.0
        self.step_wait = venv.step_wait
        venv.step_wait = self

    def __call__(self):
        start = time.perf_counter()
        result = self.step_wait()
        self.seconds += time.perf_counter() - start
        return result


def simulation_of(model):
    env = model.get_env()
    return getattr(env, "venv", env)  # the DummyVecEnv of PyBullet copies, below a ResidualVecEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=2, help="timed updates per method (each 10,000 steps)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    models = {method: build(method) for method in METHODS}
    for model, steps in models.values():  # warm-up: one update each
        model.learn(steps)
    clocks = {method: SimulationClock(simulation_of(model)) for method, (model, _) in models.items()}
    seconds = dict.fromkeys(METHODS, 0.0)
    for _ in range(args.updates):
        for method, (model, steps) in models.items():
            start = time.perf_counter()
            model.learn(steps, reset_num_timesteps=False)
            seconds[method] += time.perf_counter() - start
    steps = {method: args.updates * models[method][1] for method in METHODS}
    total = {method: 1e3 * seconds[method] / steps[method] for method in METHODS}
    simulation = {method: 1e3 * clocks[method].seconds / steps[method] for method in METHODS}
    own = {method: total[method] - simulation[method] for method in METHODS}
    print(f"ms per environment step ({args.updates} updates of {models['ppo'][1]:,} steps each):")
    for method in METHODS:
        print(f"{method:>4}: total {total[method]:6.3f} = simulation {simulation[method]:6.3f} "
              f"+ method {own[method]:6.3f}")
    for method in METHODS[1:]:
        print(f"{method} / ppo: total {total[method] / total['ppo']:5.2f}x (target <= 1.3x), "
              f"simulation {simulation[method] / simulation['ppo']:5.2f}x, method {own[method] / own['ppo']:5.2f}x")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
