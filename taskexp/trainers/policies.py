"""Stored policies loaded back and evaluated again, by the trainers' own builders.

A run's final policy is stored in one of two formats (:mod:`taskexp.agents.policies`, which the trainers
write through): ``sb3-zip`` and ``batched-state-dict``. This module rebuilds the model the run's trainer
builds and loads the stored policy into it (:func:`load_sb3_model`, :func:`load_policy`; either format loads
into the SB3 policy of the run's method), so it sits above the trainers.

:func:`evaluate_stored` repeats a run's final evaluation: an SB3 policy with
:func:`~taskexp.agents.evaluation.evaluate_policy` on the SB3 trainer's evaluation copies, a batched
one with the batched trainer's evaluation (a group of one, its own noise streams), so that with the
run's settings (``eval_episodes``, seed ``seed + EVAL_SEED_OFFSET``) it gives the stored ``eval``
numbers exactly (a batched run trained in a group of several agents: to float rounding). Its ``observe``
wraps the task's vector environment the evaluation runs on (inside any method wrapper): ``taskexp show
--job`` records the episode it renders there (:mod:`taskexp.reporting.episodes`).
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from taskexp.agents.environments import make_vec_env
from taskexp.agents.evaluation import Evaluation, evaluate_policy
from taskexp.agents.policies import BATCHED_STATE_DICT, FORMATS, SB3_ZIP, read_state_dict
from taskexp.envs import get_env_spec
from taskexp.errors import TaskexpError
from taskexp.methods import get_method
from taskexp.trainers import EVAL_SEED_OFFSET
from taskexp.trainers.batched import BatchedPPO
from taskexp.trainers.sb3 import build_model

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.vec_env import VecEnv

    from taskexp.agents.config import RunConfig

#: Wraps the task's vector environment of an evaluation (``observe`` of :func:`evaluate_stored`).
Observer = Callable[["VecEnv"], "VecEnv"]


def evaluation_env(config: RunConfig, episodes: int, seed: int, observe: Observer | None = None):
    """The SB3 trainer's final-evaluation copies: ``min(episodes, E)`` copies of the run's trial (reaching),
    episodes drawn from ``seed`` (shelf), wrapped by the method (:func:`taskexp.trainers.sb3.train`).

    :param observe: wraps the task's copies before the method does (:func:`evaluate_stored`).
    """
    copies = min(episodes, config.hyperparameters.episodes_per_update)
    physics = {"physics": config.physics} if config.physics is not None else {}
    env = make_vec_env(config.env_id, copies, seed=config.seed, episode_seed=seed, **physics)
    return get_method(config.method).wrap_env(env if observe is None else observe(env), config)


def load_sb3_model(config: RunConfig, blob: bytes, format: str, env=None) -> Any:
    """The SB3 model of ``config`` (the method's algorithm and policy, as the SB3 trainer builds them) holding
    the stored policy, on ``env`` (default: the run's evaluation copies). Either format loads."""
    if format not in FORMATS:
        raise TaskexpError(f"unknown policy format {format!r} (known: {', '.join(FORMATS)})")
    if env is None:
        env = evaluation_env(config, config.eval_episodes, config.seed)
    with warnings.catch_warnings():  # a minibatch size that does not divide the (unused) rollout of env's copies
        warnings.simplefilter("ignore", UserWarning)
        model = build_model(config, env)
    try:
        if format == SB3_ZIP:
            model.set_parameters(io.BytesIO(blob), exact_match=True, device="cpu")
        else:
            model.policy.load_state_dict(read_state_dict(blob), strict=True)
    except TaskexpError:
        raise
    except Exception as exc:  # a state of another shape or method
        raise TaskexpError(f"the stored policy does not fit the run's {config.method} policy: "
                           f"{' '.join(str(exc).split())[:300]}") from None
    return model


def load_policy(config: RunConfig, blob: bytes, format: str):
    """The stored policy as an SB3 policy (``predict``, ``predict_values``, ``evaluate_actions``)."""
    return load_sb3_model(config, blob, format).policy


def evaluate_stored(config: RunConfig, blob: bytes, format: str, episodes: int, deterministic: bool,
                    seed: int, observe: Observer | None = None) -> Evaluation:
    """Evaluate a stored policy of run ``config`` as its trainer's final evaluation does.

    :param seed: the evaluation seed: actions are sampled from it and, where every episode draws a new goal
        (shelf), the evaluation copies' episodes too (the trainers use ``config.seed + EVAL_SEED_OFFSET``).
    :param observe: wraps the task's vector environment the evaluation steps (a transparent
        ``VecEnvWrapper``, e.g. one recording its first copy); ``None``: the environment as it is.

    As in the trainers, a deterministic evaluation follows a stochastic one on the same copies; where
    episodes differ (shelf), that stochastic one is run first (and discarded) so the copies face the
    episodes the trainer's deterministic evaluation faced.
    """
    import torch

    torch.set_num_threads(1)  # as the trainers: other thread counts sum matrix products in another order
    modes = [False, True] if deterministic and get_env_spec(config.env).new_goal_each_episode else [deterministic]
    if format == BATCHED_STATE_DICT:
        return _evaluate_batched(config, read_state_dict(blob), episodes, modes, seed, observe)
    env = evaluation_env(config, episodes, seed, observe)
    try:
        model = load_sb3_model(config, blob, format, env)
        method = get_method(config.method)
        for mode in modes:
            method.prepare_evaluation(env, model, mode)
            result = evaluate_policy(model.policy, env, episodes, config.horizon, config.gamma, deterministic=mode,
                                     seed=seed)
    finally:
        env.close()
    return result


def batched_agent(config: RunConfig, state: dict, episodes: int, seed: int) -> tuple[BatchedPPO, int]:
    """A batched trainer's group of one holding ``state``, with the evaluation copies for ``episodes`` episodes
    from ``seed`` (those its final evaluation would build); the group and its copy count. The caller closes it.

    :param config: the run's configuration.
    :param state: the SB3 state dict of its stored policy.
    :param episodes: episodes to evaluate.
    :param seed: the evaluation seed.
    """
    group = BatchedPPO([config])
    try:
        group.policy.load_sb3_state_dict(0, state)
    except (KeyError, RuntimeError) as exc:
        group.close()
        raise TaskexpError(f"the stored policy does not fit the run's {config.method} policy: "
                           f"{' '.join(str(exc).split())[:300]}") from None
    copies = min(episodes, group.copies)
    if group.own_evaluation_episodes and seed != config.seed + EVAL_SEED_OFFSET:
        # the copies evaluation_env would build, from this seed
        group.eval_envs[copies] = group._make_env(group.seeds, copies, [seed])
    return group, copies


def _evaluate_batched(config: RunConfig, state: dict, episodes: int, modes: list[bool], seed: int,
                      observe: Observer | None = None) -> Evaluation:
    """The batched trainer's final evaluation of one agent holding ``state`` (a group of one), on its
    evaluation environment wrapped by ``observe``."""
    group, copies = batched_agent(config, state, episodes, seed)
    try:
        if observe is not None:
            env, _ = group.evaluation_env(copies)
            if env is group.env:  # reaching: the training copies serve
                group.env = observe(env)
            else:
                group.eval_envs[copies] = observe(env)
        for mode in modes:
            result = group.evaluate(episodes, mode, [seed])[0]
    finally:
        group.close()
    return result
