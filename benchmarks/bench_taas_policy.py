"""Cost of TAAS' ``evaluate_actions`` against the stock SB3 policy's (docs/taas.md § "Cost").

The policies are those of ``bench_training.py``'s planar section, i.e. the SB3 trainer's construction
(Table A.8 network: 64 hidden ReLU units): stock ``MlpPolicy`` and ``TAASPolicy`` (NSR 50 %, p = 0).
Both score the same 256 planar observations and actions, forward only (``torch.no_grad``) and forward
plus backward of the summed log-probabilities and values, one torch thread; the median of ``--repeats``
timings after a warm-up is printed in ms, with the ratio TAAS / stock.

Run: ``PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_taas_policy.py``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch
from benchmarks.bench_training import EPISODES, HORIZON, HYPERPARAMETERS, NET, stock_model
from stable_baselines3 import PPO

from taskexp.agents.environments import make_vec_env
from taskexp.taas.policy import TAASPolicy

BATCH = 256


def median_ms(run: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``run()`` in ms over ``repeats`` calls, after 5 untimed ones."""
    for _ in range(5):
        run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def costs(policy, obs: torch.Tensor, actions: torch.Tensor, repeats: int) -> tuple[float, float]:
    """``(forward ms, forward + backward ms)`` of ``policy.evaluate_actions(obs, actions)``."""

    def forward() -> None:
        with torch.no_grad():
            policy.evaluate_actions(obs, actions)

    def backward() -> None:
        values, log_prob, _ = policy.evaluate_actions(obs, actions)
        policy.zero_grad()
        (log_prob.sum() + values.sum()).backward()

    return median_ms(forward, repeats), median_ms(backward, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="timed calls per measurement")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (BATCH, 4))
    obs = torch.as_tensor(np.concatenate([np.sin(q), np.cos(q)], axis=1), dtype=torch.float32)
    actions = torch.as_tensor(rng.uniform(-1, 1, (BATCH, 4)), dtype=torch.float32)
    taas = PPO(TAASPolicy, make_vec_env("planar-reach", EPISODES, seed=0), n_steps=HORIZON,
               policy_kwargs=dict(NET, std=1.0, robot="planar4", observation="sincos", nsr=50.0, power=0.0),
               **HYPERPARAMETERS)
    results = {"stock SB3 MlpPolicy": costs(stock_model(1).policy, obs, actions, args.repeats),
               "TAASPolicy (NSR 50 %)": costs(taas.policy, obs, actions, args.repeats)}
    for name, (forward, backward) in results.items():
        print(f"{name:<24} forward {forward:6.3f} ms   forward + backward {backward:6.3f} ms")
    (stock_forward, stock_backward), (taas_forward, taas_backward) = results.values()
    print(f"TAAS / stock             forward {taas_forward / stock_forward:5.2f}x     "
          f"forward + backward {taas_backward / stock_backward:5.2f}x")


if __name__ == "__main__":
    main()
