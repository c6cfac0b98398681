"""Trainers: what executes a learning run (:class:`~taskexp.agents.config.RunConfig`).

* :mod:`taskexp.trainers.sb3`: one Stable-Baselines3 PPO per run, the reference.
* :mod:`taskexp.trainers.batched`: a group of runs (seeds) as one network with a leading
  agent axis (:func:`~taskexp.trainers.batched.train_group`); planar and TIAGo reaching, the shelf.

Every trainer returns the same result rows per run (``(kind, data)`` pairs, stored by the
coordinating process):

* ``eval`` (one per mode, ``stochastic`` and ``deterministic``): ``mode, episodes,
  mean_return, performance, success, rms_action_norm`` (:class:`~taskexp.agents.evaluation.Evaluation`);
* ``curve``: the periodic evaluation as one row of arrays ``step, mean_return, performance,
  success, rms_action_norm`` plus ``episodes``;
* ``train_curve``: per update, the mean undiscounted (``mean_return``) and discounted
  (``performance``) return of that update's training episodes, as arrays over ``step``
  (environment steps before the update's rollout), plus ``episodes``;
* ``summary``: ``steps, wall_s, steps_per_s, trainer`` (the batched trainer adds
  ``group_size``; its ``wall_s`` is the group's);
* ``policy`` (last; where the trainer is asked to save it, as every job of :func:`taskexp.jobs.executor.run_job`
  is): ``sha256, bytes, format, trainer, method, parameters`` and, in flight only, the bytes themselves,
  which the coordinating process writes to the artifact store (:mod:`taskexp.storage.artifacts`).
"""

from __future__ import annotations

from collections.abc import Callable

from taskexp.envs import batched_env_names

ProgressFn = Callable[[int], None]
ResultRows = list[tuple[str, dict]]

#: Evaluation sampling seed = run seed + offset (a stream of its own).
EVAL_SEED_OFFSET = 1_000_003

#: Environments the batched trainer runs: those whose :class:`~taskexp.envs.EnvSpec` has a group size
#: (a multi-trial vector environment, :func:`taskexp.trainers.batched.get_group_env`; no torch needed here).
BATCHED_ENVS = batched_env_names()


def curve_row(points: list[dict], **extra) -> dict:
    """A learning curve as one row of arrays: ``{key: [point[key] for point in points]}`` for the
    keys of the points that vary along the curve (``mode`` and ``episodes`` are dropped), plus ``extra``."""
    keys = [key for key in (points[0] if points else {"step": 0}) if key not in ("mode", "episodes")]
    return {**{key: [point[key] for point in points] for key in keys}, **extra}


def train(config, progress: ProgressFn | None = None, save_policy: bool = False,
          tensorboard: str | None = None) -> ResultRows:
    """Run ``config`` with its trainer (a batched run alone is a group of one); ``save_policy``: with a
    last ``policy`` row carrying the final policy's bytes (:mod:`taskexp.agents.policies`); ``tensorboard``:
    write the run's TensorBoard event log below that directory (:mod:`taskexp.trainers.tensorboard`)."""
    if config.trainer == "sb3":
        from taskexp.trainers.sb3 import train as train_sb3

        return train_sb3(config, progress, save_policy=save_policy, tensorboard=tensorboard)
    if config.trainer == "batched":
        from taskexp.trainers.batched import train_group

        return train_group([config], progress, save_policy=save_policy, tensorboard=tensorboard)[0]
    from taskexp.errors import TaskexpError

    raise TaskexpError(f"no trainer {config.trainer!r} for single runs")
