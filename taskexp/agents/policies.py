"""Trained policies as artifacts: serialise a run's final policy, load it back, evaluate it again.

Two formats (the ``format`` of a run's ``policy`` row, :mod:`taskexp.storage.artifacts`):

* ``sb3-zip`` (SB3 trainer): ``model.save`` of the Stable-Baselines3 algorithm, a zip (policy and
  optimizer state, hyperparameters). Loaded with ``model.set_parameters``, which reads only the
  tensors (``torch.load(weights_only=True)``), into the model the SB3 trainer builds for the run.
* ``batched-state-dict`` (batched trainer): the agent's slice of the stacked parameters under the
  names of its SB3 policy's ``state_dict()`` (:meth:`BatchedPolicy.sb3_state_dict`: the ``i``-th
  ``(S, in, out)`` weight is the transposed ``(out, in)`` ``nn.Linear`` weight of
  ``mlp_extractor.policy_net.{2k}`` / ``action_net`` / ``mlp_extractor.value_net.{2k}`` / ``value_net``;
  biases ``(S, 1, out)`` → ``(out,)``; ``log_std`` (PPO) or ``task_log_std`` and ``null_log_std`` (TAAS)),
  saved with ``torch.save``. It loads with ``strict=True`` into the SB3 policy of the same method
  (:class:`~taskexp.taas.policy.UniformInitPolicy`, :class:`~taskexp.taas.policy.TAASPolicy`), which
  then gives the batched agent's actions, values and log-probabilities (tested).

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

from taskexp.errors import TaskexpError
from taskexp.storage.artifacts import artifact_row

if TYPE_CHECKING:  # pragma: no cover
    import torch
    from stable_baselines3.common.vec_env import VecEnv

    from taskexp.agents.config import RunConfig
    from taskexp.agents.evaluation import Evaluation
    from taskexp.trainers.batched import BatchedPPO

#: Wraps the task's vector environment of an evaluation (``observe`` of :func:`evaluate_stored`).
Observer = Callable[["VecEnv"], "VecEnv"]

SB3_ZIP = "sb3-zip"
BATCHED_STATE_DICT = "batched-state-dict"
FORMATS = (SB3_ZIP, BATCHED_STATE_DICT)


def sb3_artifact(model, config: RunConfig) -> dict:
    """The in-flight ``policy`` row of an SB3 run: ``model.save`` to bytes."""
    import stable_baselines3

    buffer = io.BytesIO()
    model.save(buffer)
    parameters = sum(tensor.numel() for tensor in model.policy.state_dict().values())
    return artifact_row(buffer.getvalue(), SB3_ZIP, trainer="sb3", method=config.method, parameters=parameters,
                        stable_baselines3=stable_baselines3.__version__)


def batched_artifact(state: dict[str, torch.Tensor], config: RunConfig) -> dict:
    """The in-flight ``policy`` row of a batched run: its SB3-named state dict, ``torch.save``'d."""
    import torch

    buffer = io.BytesIO()
    torch.save(state, buffer)
    return artifact_row(buffer.getvalue(), BATCHED_STATE_DICT, trainer="batched", method=config.method,
                        parameters=sum(tensor.numel() for tensor in state.values()), torch=torch.__version__)


def read_state_dict(blob: bytes) -> dict[str, torch.Tensor]:
    """A ``batched-state-dict`` artifact's tensors (``torch.load(weights_only=True)``: no code is run)."""
    import torch

    try:
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise TaskexpError(f"cannot read the policy's state dict: {exc}") from None
    if not isinstance(state, dict):
        raise TaskexpError("the policy artifact holds no state dict")
    return state


def evaluation_env(config: RunConfig, episodes: int, seed: int, observe: Observer | None = None):
    """The SB3 trainer's final-evaluation copies: ``min(episodes, E)`` copies of the run's trial (reaching),
    episodes drawn from ``seed`` (shelf), wrapped by the method (:func:`taskexp.trainers.sb3.train`).

    :param observe: wraps the task's copies before the method does (:func:`evaluate_stored`).
    """
    from taskexp.agents.environments import make_vec_env
    from taskexp.methods import get_method

    copies = min(episodes, config.hyperparameters.episodes_per_update)
    physics = {"physics": config.physics} if config.physics is not None else {}
    env = make_vec_env(config.env_id, copies, seed=config.seed, episode_seed=seed, **physics)
    return get_method(config.method).wrap_env(env if observe is None else observe(env), config)


def load_sb3_model(config: RunConfig, blob: bytes, format: str, env=None) -> Any:
    """The SB3 model of ``config`` (the method's algorithm and policy, as the SB3 trainer builds them) holding
    the stored policy, on ``env`` (default: the run's evaluation copies). Either format loads."""
    from taskexp.trainers.sb3 import build_model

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

    from taskexp.envs import get_env_spec

    torch.set_num_threads(1)  # as the trainers: other thread counts sum matrix products in another order
    modes = [False, True] if deterministic and get_env_spec(config.env).new_goal_each_episode else [deterministic]
    if format == BATCHED_STATE_DICT:
        return _evaluate_batched(config, read_state_dict(blob), episodes, modes, seed, observe)
    from taskexp.agents.evaluation import evaluate_policy
    from taskexp.methods import get_method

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
    from taskexp.trainers import EVAL_SEED_OFFSET
    from taskexp.trainers.batched import BatchedPPO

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
