"""The Stable-Baselines3 trainer: one run, top to bottom (the reference implementation).

Environments, the method's policy and algorithm, PPO, the learning curves, the final
evaluation. Runs in a worker process (one torch thread) and touches no database: it returns
result rows (see :mod:`taskexp.trainers`) that the coordinating process stores.

Learning curves. Every update's training episodes give a curve point for free
(``train_curve``): with ``n_steps`` equal to the horizon and all copies starting together,
each rollout is exactly one episode per copy, so the point is the mean undiscounted and
discounted return of the ``episodes_per_update`` episodes the policy *before* that update
collected (``step`` = environment steps before the rollout; the first point, step 0, is the
untrained policy). Every ``curve_every`` updates a periodic evaluation of ``curve_episodes``
stochastic episodes on separate environment copies adds a ``curve`` point (success and action
norm too).
"""

from __future__ import annotations

import time

import numpy as np

from taskexp.agents.config import RunConfig
from taskexp.agents.policies import sb3_artifact
from taskexp.errors import TaskexpError
from taskexp.trainers import EVAL_SEED_OFFSET, ProgressFn, ResultRows, curve_row


def build_model(config: RunConfig, train_env):
    """The method's SB3 algorithm and policy for ``config`` on ``train_env`` (built by the method's
    :meth:`~taskexp.methods.base.Method.wrap_env`); ``n_steps`` is the horizon: one episode per copy."""
    from taskexp.methods import get_method

    method, hp = get_method(config.method), config.hyperparameters
    policy_class, policy_kwargs = method.policy(config, train_env.get_attr("robot")[0])
    model = method.algorithm()(
        policy_class, train_env, learning_rate=hp.learning_rate, n_steps=config.horizon,
        batch_size=hp.batch_size, n_epochs=hp.n_epochs, gamma=config.gamma, gae_lambda=hp.gae_lambda,
        clip_range=hp.clip_range, ent_coef=hp.ent_coef, max_grad_norm=hp.max_grad_norm,
        policy_kwargs=policy_kwargs, device="cpu", verbose=0, seed=None,  # seeded by the caller; env seeded by us
        **method.algorithm_kwargs(config),
    )
    model.action_space.seed(config.seed)
    return model


def policy_rows(model, config: RunConfig, save: bool) -> ResultRows:
    """The in-flight ``policy`` row of a trained ``model`` (``sb3-zip``, :mod:`taskexp.agents.policies`) if ``save``."""
    return [("policy", sb3_artifact(model, config))] if save else []


def normalises_advantages(config: RunConfig, returns: np.ndarray) -> bool:
    """Whether the update after a rollout with training-episode ``returns`` normalises its advantages:
    always (SB3's default), or with ``rewarded-updates`` only where an episode was rewarded."""
    return config.advantage_normalisation != "rewarded-updates" or bool(np.max(returns) > 0)


def train(config: RunConfig, progress: ProgressFn | None = None, save_policy: bool = False,
          tensorboard: str | None = None) -> ResultRows:
    """Train one agent with Stable-Baselines3 and evaluate it.

    :param progress: called with the number of environment steps done after every rollout.
    :param save_policy: add a last ``policy`` row carrying ``model.save``'s bytes (``sb3-zip``,
        :mod:`taskexp.agents.policies`; the coordinating process stores them, :meth:`Database.finish_job`).
    :param tensorboard: write the run's TensorBoard event log below this directory through SB3's own logger
        (:mod:`taskexp.trainers.tensorboard`; the same rows with or without it).
    :return: result rows: two ``eval`` rows (stochastic, deterministic), one ``curve`` row
        (periodic evaluation), one ``train_curve`` row (training episodes), the method's own
        rows (:meth:`Method.result_rows`, e.g. TSB's ``bias``) and a ``summary``.
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed

    from taskexp.agents.environments import make_vec_env
    from taskexp.agents.evaluation import evaluate_policy
    from taskexp.methods import get_method
    from taskexp.trainers import tensorboard as tb

    torch.set_num_threads(1)
    set_random_seed(config.seed)
    method = get_method(config.method)
    hp = config.hyperparameters
    eval_seed = config.seed + EVAL_SEED_OFFSET
    train_env = method.wrap_env(make_vec_env(config.env_id, hp.episodes_per_update, seed=config.seed,
                                             physics=config.physics), config)
    # Evaluation copies face the run's trial (reach tasks); where goals change every episode
    # (shelf) they draw them from their own derived seed.
    curve_env = method.wrap_env(make_vec_env(config.env_id, min(config.curve_episodes, hp.episodes_per_update),
                                             seed=config.seed, episode_seed=eval_seed, physics=config.physics),
                                config)
    model = build_model(config, train_env)
    log = tb.SB3Log(tensorboard, config, model)  # dumped by LearningCurves: once per update, at its steps
    curve: list[dict] = []
    train_curve: list[dict] = []

    def curve_point(steps: int) -> None:
        method.prepare_evaluation(curve_env, model, deterministic=False)
        result = evaluate_policy(model.policy, curve_env, config.curve_episodes, config.horizon, config.gamma,
                                 deterministic=False, seed=eval_seed + steps)
        curve.append({"step": steps, **result.to_dict()})
        log.record(tb.eval_scalars(result.to_dict(), config.horizon))

    class LearningCurves(BaseCallback):
        """Training-episode returns of every rollout, periodic evaluations and progress reports."""

        def _on_rollout_start(self) -> None:
            log.dump(self.num_timesteps, update_done=True)  # the last rollout, its update (train/*), evaluation
            self.start = self.num_timesteps
            self.t = 0
            self.returns = np.zeros(train_env.num_envs)
            self.discounted = np.zeros(train_env.num_envs)

        def _on_step(self) -> bool:
            rewards = np.asarray(self.locals["rewards"], dtype=float)
            self.returns += rewards
            self.discounted += config.gamma**self.t * rewards
            self.t += 1
            return True

        def _on_rollout_end(self) -> None:
            if self.t != config.horizon or not np.all(self.locals["dones"]):
                raise TaskexpError("training-episode curve needs rollouts of exactly one episode per copy")
            train_curve.append({"step": self.start, "mean_return": float(self.returns.mean()),
                                "performance": float(self.discounted.mean())})
            log.record(tb.rollout_scalars(train_curve[-1]["mean_return"], train_curve[-1]["performance"],
                                          config.horizon))
            model.normalize_advantage = normalises_advantages(config, self.returns)  # read by the next update
            updates = self.num_timesteps // (config.horizon * hp.episodes_per_update)
            if updates % config.curve_every == 0:
                curve_point(self.num_timesteps)
            if progress:
                progress(self.num_timesteps)

    started = time.perf_counter()
    curve_point(0)
    log.dump(0)
    model.learn(total_timesteps=config.steps, callback=LearningCurves(), log_interval=log.log_interval)
    log.close(model.num_timesteps)
    wall = time.perf_counter() - started
    eval_env = method.wrap_env(make_vec_env(config.env_id, min(config.eval_episodes, hp.episodes_per_update),
                                            seed=config.seed, episode_seed=eval_seed, physics=config.physics),
                               config)
    rows: ResultRows = []
    for deterministic in (False, True):
        method.prepare_evaluation(eval_env, model, deterministic)
        result = evaluate_policy(model.policy, eval_env, config.eval_episodes, config.horizon, config.gamma,
                                 deterministic=deterministic, seed=eval_seed)
        rows.append(("eval", result.to_dict()))
    rows.append(("curve", curve_row(curve, episodes=config.curve_episodes)))
    rows.append(("train_curve", curve_row(train_curve, episodes=hp.episodes_per_update)))
    rows.extend(method.result_rows(model))
    rows.append(("summary", {"steps": int(model.num_timesteps), "wall_s": wall,
                             "steps_per_s": model.num_timesteps / wall, "trainer": "sb3"}))
    rows.extend(policy_rows(model, config, save_policy))
    for env in (train_env, curve_env, eval_env):
        env.close()
    return rows
