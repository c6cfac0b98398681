"""Trainers: what executes a learning run (:class:`~taskexp.agents.config.RunConfig`); the registry
(:mod:`taskexp.trainers.registry`) says which trainer runs what.

* :mod:`taskexp.trainers.sb3`: one Stable-Baselines3 PPO per run, the reference.
* :mod:`taskexp.trainers.batched`: a group of runs (seeds) as one network with a leading
  agent axis (:func:`~taskexp.trainers.batched.train_group`); planar and TIAGo reaching, the shelf.
* :mod:`taskexp.trainers.policies`: a run's stored policy loaded back into the model its trainer builds,
  and evaluated again as the trainer's final evaluation does (``taskexp evaluate``, ``show --job``).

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

from taskexp.trainers.registry import BATCHED, train
from taskexp.trainers.rows import EVAL_SEED_OFFSET, ProgressFn, ResultRows, curve_row

#: Environments the batched trainer runs: those whose :class:`~taskexp.envs.EnvSpec` has a group size
#: (a multi-trial vector environment, :func:`taskexp.trainers.batched.get_group_env`; no torch needed here).
BATCHED_ENVS = BATCHED.envs()

__all__ = ["BATCHED_ENVS", "EVAL_SEED_OFFSET", "ProgressFn", "ResultRows", "curve_row", "train"]
