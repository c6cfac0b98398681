"""One training run, top to bottom: environments, policy, PPO, learning curve, final evaluation.

Runs in a worker process (one torch thread). It touches no database: it returns result
rows that the coordinating process stores.
"""

from __future__ import annotations

import time
from typing import Callable

from taskexp.agents.config import RunConfig

ProgressFn = Callable[[int], None]

EVAL_SEED_OFFSET = 1_000_003  # evaluation sampling seed = run seed + offset (a different stream)


def policy_and_kwargs(config: RunConfig, robot) -> tuple[type, dict]:
    """The SB3 policy class and its ``policy_kwargs`` for a run."""
    import torch.nn as nn

    from taskexp.envs import get_env_spec
    from taskexp.taas.policy import TAASPolicy, UniformInitPolicy

    hp = config.hyperparameters
    net_arch = dict(pi=[hp.policy_hidden] * hp.hidden_layers, vf=[hp.value_hidden] * hp.hidden_layers)
    common = dict(net_arch=net_arch, activation_fn=nn.ReLU, init_uniform=hp.init_uniform)
    if config.method == "ppo":
        return UniformInitPolicy, dict(common, std=config.std)
    observation = "sincos" if get_env_spec(config.env).name == "planar-reach" else "angles"
    return TAASPolicy, dict(common, robot=robot, observation=observation, std=config.std, nsr=config.nsr,
                            power=config.power)


def train(config: RunConfig, progress: ProgressFn | None = None) -> list[tuple[str, dict]]:
    """Train one agent and evaluate it.

    :param progress: called with the number of environment steps done after every rollout.
    :return: result rows ``(kind, data)``: two ``eval`` rows (stochastic, deterministic),
        ``curve`` rows (learning curve) and one ``summary`` row.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed

    from taskexp.agents.environments import make_vec_env
    from taskexp.agents.evaluation import evaluate_policy

    torch.set_num_threads(1)
    set_random_seed(config.seed)
    hp = config.hyperparameters
    eval_seed = config.seed + EVAL_SEED_OFFSET
    train_env = make_vec_env(config.env, hp.episodes_per_update, seed=config.seed)
    # Evaluation copies face the run's trial (reach tasks); where goals change every episode
    # (shelf) they draw them from their own derived seed.
    curve_env = make_vec_env(config.env, min(config.curve_episodes, hp.episodes_per_update), seed=config.seed,
                             episode_seed=eval_seed)
    policy_class, policy_kwargs = policy_and_kwargs(config, train_env.get_attr("robot")[0])
    model = PPO(
        policy_class, train_env, learning_rate=hp.learning_rate, n_steps=config.horizon,
        batch_size=hp.batch_size, n_epochs=hp.n_epochs, gamma=config.gamma, gae_lambda=hp.gae_lambda,
        clip_range=hp.clip_range, ent_coef=hp.ent_coef, max_grad_norm=hp.max_grad_norm,
        policy_kwargs=policy_kwargs, device="cpu", verbose=0, seed=None,  # seeded above; env seeded by us
    )
    model.action_space.seed(config.seed)
    curve: list[dict] = []

    def curve_point(steps: int) -> None:
        result = evaluate_policy(model.policy, curve_env, config.curve_episodes, config.horizon, config.gamma,
                                 deterministic=False, seed=eval_seed + steps)
        curve.append({"step": steps, **result.to_dict()})

    class LearningCurve(BaseCallback):
        """Learning-curve evaluation every ``curve_every`` updates, and progress reports."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            updates = self.num_timesteps // (config.horizon * hp.episodes_per_update)
            if updates % config.curve_every == 0:
                curve_point(self.num_timesteps)
            if progress:
                progress(self.num_timesteps)

    started = time.perf_counter()
    curve_point(0)
    model.learn(total_timesteps=config.steps, callback=LearningCurve())
    wall = time.perf_counter() - started
    eval_env = make_vec_env(config.env, min(config.eval_episodes, hp.episodes_per_update), seed=config.seed,
                            episode_seed=eval_seed)
    rows: list[tuple[str, dict]] = []
    for deterministic in (False, True):
        result = evaluate_policy(model.policy, eval_env, config.eval_episodes, config.horizon, config.gamma,
                                 deterministic=deterministic, seed=eval_seed)
        rows.append(("eval", result.to_dict()))
    rows += [("curve", point) for point in curve]
    rows.append(("summary", {"steps": int(model.num_timesteps), "wall_s": wall,
                             "steps_per_s": model.num_timesteps / wall}))
    for env in (train_env, curve_env, eval_env):
        env.close()
    return rows
