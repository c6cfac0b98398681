"""The RRL base controller alone (a zero residual): what RRL starts from (thesis §5.3.1, Fig. 5.4 at step 0).

Not a timing: a measurement of the controller ``b = J_0(q)† d(goal, q)`` (thesis §2.3; spec [T2], [T3])
executed with ``a = 0`` (but see ``--gain``) for whole episodes (the task's horizon), per environment:

* **mean return**, **performance** (mean discounted return) and **success** (share of trials whose
  mean return is at least 100), as :func:`~taskexp.agents.evaluation.evaluate_policy` defines them;
* **reached**: the share of episodes in which the end-effector comes within the goal radius at all,
  and the median step of its first arrival among those episodes;
* **final distance**: the median end-effector distance to the goal at the last step, and **closing**:
  the share of never-reached episodes whose distance still fell by more than 2 cm over the second
  half of the episode (the controller was still on its way when the horizon ended, not stuck).

Every episode is its own: trial ``k`` of a task with a new goal every episode (the shelf) runs the
copies seeded ``k·episodes … (k+1)·episodes − 1``, so trials share no episode. The row
``tiago-shelf/no-boxes`` is the shelf task with its boxes removed (same goals, same start
configurations): what the boards and walls cost the controller. ``--gain G`` runs ``u = G·b`` instead
(the residual ``a = (G − 1)·b``, with ``b`` read from the observation ``[obs, b]``): how much of the
failure is the controller's speed. The thesis states no gain (``G = 1``).

``--residual-std S`` adds zero-mean Gaussian residual noise ``a ~ N(0, S² I)`` to every command (RRL at
step 0 with Table A.12's Std 1.0: ``--residual-std 1``); ``--policy noise`` drops the controller and
executes the noise alone (PPO's pure exploration at step 0). The noise of trial ``k`` is seeded ``k``.
Rows ``<shelf env>/no-boxes`` exist for every shelf version (``tiago-shelf/no-boxes``,
``tiago-shelf-v1/no-boxes``).

Run: ``PYTHONPATH=$PWD .venv/bin/python benchmarks/controller_alone.py [--episodes 10] [--trials 3] [--gain 1]
[--residual-std 0] [--policy controller|noise] [--env tiago-shelf-v1,tiago-shelf-v1/no-boxes]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from taskexp.agents.config import RunConfig
from taskexp.agents.environments import copy_seeds, make_vec_env
from taskexp.agents.evaluation import SUCCESS_RETURN
from taskexp.envs import get_env_spec
from taskexp.envs.tiago.shelf import TiagoShelfEnv
from taskexp.envs.tiago.vec import tiago_vec_env
from taskexp.methods import get_method

NO_BOXES = "/no-boxes"


class ShelfWithoutBoxes(TiagoShelfEnv):
    """The shelf task (goals, start configurations, 100 Hz) with no shelf boxes to collide with."""

    def _obstacles(self):
        return []


def _task(env: str) -> str:
    """The registered task behind a row name (``<shelf>/no-boxes`` is the shelf task ``<shelf>``)."""
    return env.removesuffix(NO_BOXES)


def _vec_env(env: str, episodes: int, seed: int):
    """``episodes`` copies of ``env`` for trial ``seed``, episodes distinct across trials."""
    spec = get_env_spec(_task(env))
    episode_seed = seed * episodes if spec.new_goal_each_episode else None
    if env.endswith(NO_BOXES):
        return tiago_vec_env(ShelfWithoutBoxes, copy_seeds(spec.name, episodes, seed, episode_seed), spec.horizon,
                             **spec.kwargs)
    return make_vec_env(spec.name, episodes, seed=seed, episode_seed=episode_seed)


def measure(env: str, trials: int, episodes: int, gain: float = 1.0, residual_std: float = 0.0,
            controller: bool = True) -> dict[str, np.ndarray]:
    """Per episode (``trials × episodes``): return, discounted return, first in-goal step (−1: never),
    goal distance at half the horizon and at its last step."""
    spec = get_env_spec(_task(env))
    returns, discounted, first, halfway, final = [], [], [], [], []
    for seed in range(trials):
        config = RunConfig(spec.name, "rrl", std=1.0, seed=seed, steps=1000)
        vec_env = _vec_env(env, episodes, seed)
        if controller:
            vec_env = get_method("rrl").wrap_env(vec_env, config)
        shape = vec_env.action_space.shape
        assert shape is not None  # a Box
        noise = np.random.default_rng(seed)
        observation = vec_env.reset()
        episode_return, episode_discounted = np.zeros(episodes), np.zeros(episodes)
        first_step = np.full(episodes, -1)
        for t in range(spec.horizon):
            bias = np.asarray(observation)[:, -shape[0]:] if controller else 0.0  # b: the last n entries of [obs, b]
            residual = (gain - 1.0) * bias + residual_std * noise.standard_normal((episodes, shape[0]))
            observation, rewards, _, infos = vec_env.step(residual.astype(np.float32))
            episode_return += rewards
            episode_discounted += spec.gamma**t * rewards
            first_step[(first_step < 0) & (rewards > 0)] = t
            if t == spec.horizon // 2:
                halfway.append([info["distance"] for info in infos])
        final.append([info["distance"] for info in infos])
        vec_env.close()
        returns.append(episode_return)
        discounted.append(episode_discounted)
        first.append(first_step)
    return {"return": np.array(returns), "discounted": np.array(discounted), "first": np.array(first),
            "halfway": np.array(halfway), "final": np.array(final)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="episodes per trial")
    parser.add_argument("--trials", type=int, default=3, help="trials (seeds) per environment")
    parser.add_argument("--env", default=f"planar-reach,tiago-reach,tiago-shelf,tiago-shelf{NO_BOXES},"
                                         f"tiago-reach-v1,tiago-shelf-v1,tiago-shelf-v1{NO_BOXES}")
    parser.add_argument("--gain", type=float, default=1.0, help="run u = gain · b (the thesis: 1)")
    parser.add_argument("--residual-std", type=float, default=0.0, help="residual noise a ~ N(0, S² I)")
    parser.add_argument("--policy", choices=("controller", "noise"), default="controller",
                        help="controller: u = G·b + a; noise: u = a (PPO's pure noise, no controller)")
    args = parser.parse_args()
    print(f"# policy {args.policy}, gain {args.gain:g}, residual std {args.residual_std:g}")
    print(f"{'env':<24} {'episodes':>8} {'mean return':>12} {'performance':>12} {'success':>8} "
          f"{'reached':>8} {'first arrival':>14} {'final distance':>15} {'closing':>8}")
    for env in args.env.split(","):
        result = measure(env, args.trials, args.episodes, args.gain, args.residual_std, args.policy == "controller")
        reached = result["first"] >= 0
        arrival = f"{np.median(result['first'][reached]):.0f}" if reached.any() else "-"
        success = (result["return"].mean(axis=1) >= SUCCESS_RETURN).mean()
        progress = (result["halfway"] - result["final"])[~reached]
        closing = f"{(progress > 0.02).mean():.0%}" if progress.size else "-"
        print(f"{env:<24} {result['return'].size:>8} {result['return'].mean():>12.1f} "
              f"{result['discounted'].mean():>12.2f} {success:>8.0%} {reached.mean():>8.0%} {arrival:>14} "
              f"{np.median(result['final']):>13.2f} m {closing:>8}")


if __name__ == "__main__":
    main()
