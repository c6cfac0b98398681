"""Measure every candidate action norm of a stored policy (docs/action_norm.md): the trainer's own final
evaluations, stochastic then deterministic, with their actions recorded
(:class:`~taskexp.agents.action_norms.ActionTrace`).

The batched trainer's evaluation (:meth:`BatchedPPO.evaluate`, a group of one) is recorded by wrapping its
clipping (which gets the unclipped actions) and its policy's sampling (which gets the mean actions); the SB3
trainer's (:func:`~taskexp.agents.evaluation.evaluate_policy`) by wrapping the policy's ``_predict`` and
``evaluate_policy``'s ``on_step``. Nothing else changes: the evaluations' numbers are those
:func:`~taskexp.trainers.policies.evaluate_stored` gives.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from taskexp.agents.action_norms import ActionNorms, ActionTrace, candidates, check_trace, learned_stds

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.agents.config import RunConfig
    from taskexp.agents.evaluation import Evaluation


def measure_stored(config: RunConfig, blob: bytes, format: str, episodes: int, seed: int) -> ActionNorms:
    """Every candidate of a stored policy of run ``config``: its stochastic and then its deterministic evaluation
    (as :func:`~taskexp.trainers.policies.evaluate_stored`), recorded.

    :param blob: the policy artifact's bytes; :param format: its format (:data:`~taskexp.agents.policies.FORMATS`).
    :param episodes: evaluation episodes per mode; :param seed: the evaluation seed (the trainers' is
        ``config.seed + EVAL_SEED_OFFSET``).
    """
    import torch

    from taskexp.agents.policies import BATCHED_STATE_DICT, read_state_dict

    torch.set_num_threads(1)  # as the trainers and evaluate_stored
    if format == BATCHED_STATE_DICT:
        state = read_state_dict(blob)
        traces, evaluations = _measure_batched(config, state, episodes, seed)
    else:
        traces, evaluations, state = _measure_sb3(config, blob, format, episodes, seed)
    values, noise = candidates(traces["stochastic"], traces["deterministic"])
    check_trace(values, evaluations["stochastic"])
    return ActionNorms(values, evaluations, noise, learned_stds(state))


def _recording(function: Callable, record: Callable[[Any, Any], None]) -> Callable:
    """``function`` that also hands its arguments' first item and its result to ``record``."""

    def wrapped(*args, **kwargs):
        result = function(*args, **kwargs)
        record(args, result)
        return result

    return wrapped


def _measure_batched(config: RunConfig, state: dict, episodes: int, seed: int
                     ) -> tuple[dict[str, ActionTrace], dict[str, Evaluation]]:
    """The batched trainer's evaluations of a group of one holding ``state``, with its clipping and sampling
    recorded (:meth:`BatchedPPO._clip` gets the unclipped actions, :meth:`BatchedPolicy.act` gives the means)."""
    from taskexp.trainers.policies import batched_agent

    group, copies = batched_agent(config, state, episodes, seed)  # as evaluate_stored
    traces: dict[str, ActionTrace] = {}
    evaluations: dict[str, Evaluation] = {}
    clip, act = group._clip, group.policy.act
    try:
        env = group.evaluation_env(copies)[0]  # the one evaluate steps (built once per copy count)
        step = env.step
        for deterministic in (False, True):
            trace = ActionTrace(copies, config.horizon)
            residual = [False]

            def on_clip(args, sent, trace=trace, deterministic=deterministic):
                raw = np.array(args[0].numpy())
                trace.unclipped.append(raw)
                trace.sent.append(sent)
                if deterministic:
                    trace.means.append(raw)

            def on_act(_, result, trace=trace):
                trace.means.append(np.array(result[0].numpy()))

            def on_step(args, _, trace=trace, residual=residual):
                executed = getattr(env, "executed_actions", None)  # residual methods send u = a + b
                if executed is not None:
                    residual[0] = True
                    trace.sent[-1] = np.array(executed, dtype=float).reshape(-1, executed.shape[-1])[:copies]

            group._clip = _recording(clip, on_clip)  # type: ignore[method-assign]
            group.policy.act = _recording(act, on_act)  # type: ignore[method-assign]
            env.step = _recording(step, on_step)
            mode = "deterministic" if deterministic else "stochastic"
            evaluations[mode] = group.evaluate(episodes, deterministic, [seed])[0]
            env.step = step
            if residual[0]:  # only the sent action u = a + b is known
                trace.unclipped.clear()
                trace.means.clear()
            traces[mode] = trace
    finally:
        group._clip, group.policy.act = clip, act  # type: ignore[method-assign]
        group.close()
    return traces, evaluations


def _measure_sb3(config: RunConfig, blob: bytes, format: str, episodes: int, seed: int
                 ) -> tuple[dict[str, ActionTrace], dict[str, Evaluation], dict]:
    """:func:`~taskexp.agents.evaluation.evaluate_policy` on the SB3 trainer's evaluation copies, with the policy's
    ``_predict`` (unclipped actions; the mean action by a second, deterministic ``_predict``, which draws no
    random numbers) and the sent actions recorded."""
    import torch

    from taskexp.agents.evaluation import evaluate_policy
    from taskexp.trainers.policies import evaluation_env, load_sb3_model
    from taskexp.methods import get_method

    env = evaluation_env(config, episodes, seed)
    traces: dict[str, ActionTrace] = {}
    evaluations: dict[str, Evaluation] = {}
    try:
        model = load_sb3_model(config, blob, format, env)
        policy = model.policy
        residual = hasattr(env, "executed_actions")
        predict = policy._predict
        method = get_method(config.method)
        for deterministic in (False, True):
            trace = ActionTrace(env.num_envs, config.horizon)

            def recorded_predict(observation, deterministic=False, trace=trace):
                actions = predict(observation, deterministic=deterministic)
                if not residual:
                    trace.unclipped.append(actions.detach().cpu().numpy())
                    mean = actions if deterministic else predict(observation, deterministic=True)
                    trace.means.append(mean.detach().cpu().numpy())
                return actions

            def on_step(_, executed, trace=trace):
                trace.sent.append(np.array(executed, dtype=float))

            policy._predict = recorded_predict
            method.prepare_evaluation(env, model, deterministic)
            mode = "deterministic" if deterministic else "stochastic"
            with torch.no_grad():
                evaluations[mode] = evaluate_policy(policy, env, episodes, config.horizon, config.gamma,
                                                    deterministic=deterministic, seed=seed, on_step=on_step)
            traces[mode] = trace
        state = policy.state_dict()
    finally:
        env.close()
    return traces, evaluations, state
