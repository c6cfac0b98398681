"""The RRL base controller alone (a zero residual): what RRL starts from (thesis §5.3.1, Fig. 5.4 at step 0).

Not a timing: a measurement of the controller ``b = J_0(q)† d(goal, q)`` (thesis §2.3; spec [T2], [T3])
executed with ``a = 0`` in each environment, evaluated as every run is (:func:`evaluate_policy`:
success = mean undiscounted return ≥ 100, performance = mean discounted return), over fresh trials.

Run: ``PYTHONPATH=$PWD .venv/bin/python benchmarks/controller_alone.py [--episodes 20] [--trials 5]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import make_vec_env
from taskexp.agents.evaluation import evaluate_policy
from taskexp.envs import get_env_spec
from taskexp.methods import get_method


class ZeroResidual:
    """A policy whose residual is always zero: ``u = b``."""

    def __init__(self, n: int) -> None:
        self.n = n

    def predict(self, obs, deterministic: bool = True):
        return np.zeros((len(obs), self.n), dtype=np.float32), None


def measure(env: str, trials: int, episodes: int) -> list[tuple[float, float, bool]]:
    """Per trial (seed): mean return, performance, success of the base controller alone."""
    spec = get_env_spec(env)
    results = []
    for seed in range(trials):
        config = RunConfig(env, "rrl", std=1.0, seed=seed, steps=1000)
        vec_env = get_method("rrl").wrap_env(make_vec_env(env, min(episodes, 10), seed=seed), config)
        shape = vec_env.action_space.shape
        assert shape is not None  # a Box
        evaluation = evaluate_policy(ZeroResidual(shape[0]), vec_env, episodes, spec.horizon,
                                     spec.gamma, deterministic=True, seed=seed)
        vec_env.close()
        results.append((evaluation.mean_return, evaluation.performance, evaluation.success))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes per trial")
    parser.add_argument("--trials", type=int, default=5, help="trials (seeds) per environment")
    parser.add_argument("--env", default="planar-reach,tiago-reach,tiago-shelf")
    args = parser.parse_args()
    print(f"{'env':<14} {'trials':>6} {'mean return':>12} {'performance':>12} {'success':>8}")
    for env in args.env.split(","):
        results = np.array(measure(env, args.trials, args.episodes), dtype=float)
        print(f"{env:<14} {len(results):>6} {results[:, 0].mean():>12.1f} {results[:, 1].mean():>12.2f} "
              f"{results[:, 2].mean():>8.0%}")


if __name__ == "__main__":
    main()
