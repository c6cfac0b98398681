"""The group and its schedule: :class:`BatchedPPO` (S agents' policy, optimizer, environments, streams,
evaluations) and :func:`train_group` (the SB3 trainer's schedule around :mod:`~taskexp.trainers.batched.ppo`)."""

from __future__ import annotations

import ctypes
import time
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import torch

from taskexp.agents.config import RunConfig
from taskexp.agents.evaluation import SUCCESS_RETURN, Evaluation
from taskexp.envs import get_env_spec
from taskexp.errors import TaskexpError
from taskexp.methods import get_method
from taskexp.trainers import EVAL_SEED_OFFSET, ProgressFn, ResultRows, curve_row
from taskexp.trainers.batched.envs import get_group_env
from taskexp.trainers.batched.groups import check_group
from taskexp.trainers.batched.heads import BiasedGaussianHead, BiasEpisodes, EpisodeNoiseHead, HeldNoise
from taskexp.trainers.batched.policy import BatchedPolicy, agent_generator
from taskexp.trainers.batched.ppo import Batch, Rollout, collect_rollout, make_optimizer, ppo_update, \
    returns_and_advantages
from taskexp.trainers.batched.statistics import update_statistics

#: glibc ``mallopt`` parameters (malloc.h) and the values the batched trainer runs with.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 * 2**20  # glibc's maximum
TRIM_THRESHOLD = 2**31 - 1  # mallopt takes an int: ~2 GiB


def tune_malloc() -> bool:
    """Keep freed memory in the process (glibc): ``M_MMAP_THRESHOLD`` = 32 MiB, ``M_TRIM_THRESHOLD`` ≈ 2 GiB.

    The update's temporaries are 0.1–2 MB. With glibc's defaults they are ``mmap``-ed and
    returned to the system on every free, and faulted in again (≈ 10⁵ minor page faults per
    update at S = 25); the environment variables ``MALLOC_MMAP_THRESHOLD_`` /
    ``MALLOC_TRIM_THRESHOLD_`` do the same before a process starts. Applies to allocations
    from now on; returns ``False`` where there is no glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    mmap_set = bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
    return mmap_set and bool(libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


class BatchedPPO:
    """S PPO agents of one group: their policy, optimizer, training environment and streams.

    :param configs: the runs (:func:`check_group` must accept them).
    """

    def __init__(self, configs: Sequence[RunConfig]):
        check_group(configs)
        torch.set_num_threads(1)  # one core per group; the sweep runs groups side by side
        self.configs = list(configs)
        first = configs[0]
        self.hp = first.hyperparameters
        self.agents, self.copies, self.horizon, self.gamma = len(configs), self.hp.episodes_per_update, \
            first.horizon, first.gamma
        self.seeds = [config.seed for config in configs]
        make_env = get_group_env(first.env_id, first.physics)  # check_group: one env id (arm) and physics
        assert make_env is not None  # check_group
        self._make_group_env = make_env
        self.method = get_method(first.method)
        group_env = make_env(self.seeds, self.copies)
        self.env = cast(Any, self.method.wrap_env(group_env, first))  # a VecEnv with the group env's extras
        self.robot = self.env.get_attr("robot")[0]
        self.low, self.high = self.env.action_space.low, self.env.action_space.high
        self.obs_dim = self.env.observation_space.shape[0]
        spec = get_env_spec(first.env_id)
        # the critic reads the environment's observation; a method's wrapper may append what only the actor
        # sees (the residual methods' base action, :class:`~taskexp.methods.residual.EnvObservationCritic`)
        self.policy = BatchedPolicy(configs, self.robot, spec.observation, self.obs_dim,
                                    critic_inputs=group_env.observation_space.shape[0])
        self.optimizer = make_optimizer(self.policy.parameters(), self.hp.learning_rate)
        self.noise_streams = [agent_generator(seed, "noise") for seed in self.seeds]
        self.minibatch_streams = [agent_generator(seed, "minibatch") for seed in self.seeds]
        #: Whether evaluations see episodes of their own (shelf: new goals from the evaluation seeds)
        #: rather than the run's trial, which the training copies face already.
        self.own_evaluation_episodes = spec.new_goal_each_episode
        self.eval_envs: dict[int, Any] = {}  # evaluation environments by copies per agent (own episodes only)
        self.obs = self._tensor(self.env.reset(), self.copies)
        self.episode_starts = torch.ones(self.agents, self.copies)
        self.steps_done = 0  # environment steps of every agent so far
        #: TSB: the bias samples of the last rollout's episodes and every rollout's (:meth:`result_rows`).
        self.bias: BiasEpisodes | None = None
        self.bias_history: list[list[dict[str, Any]]] = [[] for _ in configs]

    def _make_env(self, seeds: Sequence[int], copies: int, episode_seeds: Sequence[int] | None = None) -> Any:
        """The group environment of ``seeds`` × ``copies`` as the method's policy acts in it
        (:meth:`~taskexp.methods.base.Method.wrap_env`: unchanged for ``ppo`` and ``taas``; RRL's
        :class:`~taskexp.methods.residual.ResidualVecEnv` executes ``u = a + G·b`` on every copy)."""
        return cast(Any, self.method.wrap_env(self._make_group_env(seeds, copies, episode_seeds), self.configs[0]))

    def _tensor(self, obs: np.ndarray, copies: int) -> torch.Tensor:
        return torch.from_numpy(obs).view(self.agents, copies, -1)

    def _noise(self, streams: Sequence[torch.Generator], copies: int) -> torch.Tensor | HeldNoise:
        """The noise ``(T, S, copies, d)`` of one horizon, agent s's from ``streams[s]``: standard-normal draws, or
        (an :data:`~taskexp.trainers.batched.heads.EpisodeNoiseHead`: colored sequences, gSDE's matrices) the noise
        of the episode every copy starts now (its ``episode_noise``; a rollout and an evaluation round are one
        episode per copy)."""
        head = self.policy.head
        if isinstance(head, EpisodeNoiseHead):
            return head.episode_noise(streams, copies, self.horizon)
        shape = (self.horizon, copies, head.noise_dim)
        return torch.stack([torch.randn(shape, generator=stream) for stream in streams], 1)

    def _clip(self, actions: torch.Tensor) -> np.ndarray:
        """Actions as sent to the environment: clipped to the action box (SB3), ``(S·copies, n)``."""
        return np.clip(actions.reshape(-1, actions.shape[-1]).numpy(), self.low, self.high)

    def _start_biased_episodes(self, env, copies: int,
                               streams: Sequence[torch.Generator] | None) -> tuple[np.ndarray, BiasEpisodes]:
        """TSB: draw every copy's bias target ``x ~ φ(·|c)`` (``streams=None``: ``μ(c)``) and set it on ``env``
        (all copies at the start of an episode, :meth:`ResidualVecEnv.retarget`).

        :return: the observations with the new base action, and the samples."""
        head = cast(BiasedGaussianHead, self.policy.head)
        contexts = torch.as_tensor(env.contexts, dtype=torch.float32).view(self.agents, copies, -1)
        noise = None if streams is None else \
            torch.stack([torch.randn(contexts.shape[1:], generator=stream) for stream in streams])
        bias = head.sample_episodes(contexts, noise)
        return env.retarget(bias.targets.reshape(-1, contexts.shape[-1]).double().numpy()), bias

    def collect_rollout(self) -> Rollout:
        """One horizon of every copy (:func:`~taskexp.trainers.batched.ppo.collect_rollout`); the copies
        continue from where the last rollout left them. TSB: first each copy's bias sample for its episode,
        from the agent's noise stream (:class:`~taskexp.methods.tsb_sb3.TSBPPO.collect_rollouts`). Colored: every
        copy starts an episode here (the last rollout ended all), so each draws its new sequences now, as
        :class:`~taskexp.methods.colored_sb3.ColoredNoiseVecEnv` does at every episode start."""
        head = self.policy.head
        if isinstance(head, BiasedGaussianHead):
            obs, self.bias = self._start_biased_episodes(self.env, self.copies, self.noise_streams)
            self.obs = self._tensor(obs, self.copies)
            with torch.no_grad():
                mean, sigma = head.bias_distribution(self.bias.contexts).mean, head.bias_log_std.exp()
            for s, history in enumerate(self.bias_history):
                history.append({"step": self.steps_done, "sigma": float(sigma[s, 0]), "mean": mean[s].numpy(),
                                "goal": self.bias.contexts[s].numpy(), "sample": self.bias.targets[s].numpy()})
        if isinstance(head, EpisodeNoiseHead) and not bool(self.episode_starts.all()):
            raise TaskexpError(f"{self.method.name} draws its noise per episode: every copy must start one at a "
                               "rollout")
        noise = self._noise(self.noise_streams, self.copies)
        rollout, self.obs, self.episode_starts = collect_rollout(self.policy, self.env, self.obs, self.episode_starts,
                                                                 noise, self.gamma, self._clip)
        self.steps_done += self.copies * self.horizon
        return rollout

    def train(self, rollout: Rollout, statistics: bool = False) -> list[dict[str, float]] | None:
        """GAE, then the PPO update of every agent; ``statistics``: return each agent's ``train/*`` scalars
        (:func:`update_statistics`, for ``--tensorboard``; the update is the same)."""
        advantages, returns = returns_and_advantages(rollout.rewards, rollout.values, rollout.episode_starts,
                                                     rollout.last_values, rollout.last_dones, self.gamma,
                                                     self.hp.gae_lambda)
        batch = Batch.from_rollout(rollout, advantages, returns, self.policy.head, self.bias)
        samples = batch.advantages.shape[1]
        stats: dict[str, list] | None = {} if statistics else None
        ppo_update(self.policy, self.optimizer, batch, self.hp,
                   lambda: torch.stack([torch.randperm(samples, generator=g) for g in self.minibatch_streams]), stats)
        if stats is None:
            return None
        return update_statistics(stats, -(-samples // self.hp.batch_size), rollout.values, returns, self.policy.head)

    def evaluation_env(self, copies: int):
        """The environment of an evaluation with ``copies`` copies per agent (``copies ≤ E``), and its copies per agent.

        As the SB3 trainer's curve and evaluation environments,
        ``make_vec_env(env, copies, seed, episode_seed=seed + EVAL_SEED_OFFSET)`` per agent. Where a
        run keeps one trial (reaching), those copies face exactly the trial the training copies face,
        so the training environment itself serves (its first ``copies`` copies per agent count;
        :meth:`evaluate` restarts it afterwards, which puts every copy back where the rollout left it:
        at the start of its trial). Where every episode draws a new goal (shelf), the copies are
        built once per copy count and continue their episode streams from one evaluation to the
        next, as the SB3 trainer's curve environment does; :meth:`restart_evaluations` discards them.
        """
        if not self.own_evaluation_episodes:
            return self.env, self.copies
        if copies not in self.eval_envs:
            self.eval_envs[copies] = self._make_env(self.seeds, copies,
                                                    [seed + EVAL_SEED_OFFSET for seed in self.seeds])
        return self.eval_envs[copies], copies

    def restart_evaluations(self) -> None:
        """Close the evaluation environments: the next evaluation gets fresh copies (as the SB3 trainer
        builds its final evaluation environment after training; a PyBullet copy holds ~29 MiB)."""
        for env in self.eval_envs.values():
            env.close()
        self.eval_envs.clear()

    @torch.no_grad()
    def evaluate(self, episodes: int, deterministic: bool, seeds: Sequence[int]) -> list[Evaluation]:
        """Every agent's :func:`taskexp.agents.evaluation.evaluate_policy`, all at once.

        ``min(episodes, E)`` copies per agent (:meth:`evaluation_env`) run ``ceil(episodes / copies)``
        rounds of one horizon; stochastic actions are drawn from the agent's stream
        ``seeds[s]``. Metrics as there (extra copies of the last round count for the action norm only).
        """
        copies = min(episodes, self.copies)
        env, env_copies = self.evaluation_env(copies)
        if env is self.env and not bool(self.episode_starts.all()):
            raise TaskexpError("an evaluation on the training copies needs them at the start of their episodes")
        streams = [torch.Generator().manual_seed(seed) for seed in seeds]
        rounds = -(-episodes // copies)
        returns = np.zeros((rounds, self.agents, copies))
        discounted = np.zeros((rounds, self.agents, copies))
        squared_norms = np.zeros((self.agents, copies))
        sent = np.zeros((self.agents, env_copies, self.robot.n), dtype=np.float32)  # other copies stand still
        biased = isinstance(self.policy.head, BiasedGaussianHead)
        for round_ in range(rounds):
            reset = env.reset()
            if biased:  # TSB: x ~ φ(·|c) per copy (deterministic: μ(c)), as TSBMethod.prepare_evaluation
                reset = self._start_biased_episodes(env, env_copies, None if deterministic else streams)[0]
            obs = self._tensor(reset, env_copies)[:, :copies]
            noise = None if deterministic else self._noise(streams, copies)
            for t in range(self.horizon):
                actions = self.policy.policy_net(obs) if noise is None else self.policy.act(obs, noise[t])[1]
                actions = self._clip(actions)
                sent[:, :copies] = actions.reshape(self.agents, copies, -1)
                next_obs, rewards, _, _ = env.step(sent.reshape(-1, self.robot.n))
                executed = getattr(env, "executed_actions", None)  # residual methods send u = a + b (its norm counts)
                if executed is not None:
                    actions = executed.reshape(self.agents, env_copies, -1)[:, :copies]
                obs = self._tensor(next_obs, env_copies)[:, :copies]
                rewards = rewards.reshape(self.agents, env_copies)[:, :copies]
                returns[round_] += rewards
                discounted[round_] += self.gamma**t * rewards
                squared_norms += np.sum(actions.astype(float) ** 2, axis=-1).reshape(self.agents, copies)
        if env is self.env:  # back to where the rollout left the training copies
            self.obs = self._tensor(env.reset(), self.copies)
        returns = returns.transpose(1, 0, 2).reshape(self.agents, -1)[:, :episodes]
        discounted = discounted.transpose(1, 0, 2).reshape(self.agents, -1)[:, :episodes]
        rms = np.sqrt(squared_norms.mean(-1) / (rounds * self.horizon))
        return [Evaluation(mode="deterministic" if deterministic else "stochastic", episodes=episodes,
                           mean_return=float(returns[s].mean()), performance=float(discounted[s].mean()),
                           success=bool(returns[s].mean() >= SUCCESS_RETURN), rms_action_norm=float(rms[s]))
                for s in range(self.agents)]

    def result_rows(self, agent: int) -> ResultRows:
        """The method's own rows of agent ``agent`` (:meth:`~taskexp.methods.base.Method.result_rows`): TSB's
        ``bias`` row (:func:`~taskexp.methods.tsb_sb3.bias_row`), none for the others."""
        head = self.policy.head
        if not isinstance(head, BiasedGaussianHead):
            return []
        from taskexp.methods.tsb_sb3 import bias_row

        return [("bias", bias_row(self.bias_history[agent], self.copies, head.prior_centre, head.initial_bias_std,
                                  head.bias_weight[agent].detach(), head.bias_offset[agent, 0].detach(),
                                  float(head.bias_log_std[agent, 0].detach().exp())))]

    def close(self) -> None:
        self.restart_evaluations()
        self.env.close()


def train_group(configs: Sequence[RunConfig], progress: ProgressFn | None = None,
                save_policy: bool = False, tensorboard: str | None = None) -> list[ResultRows]:
    """Train the runs ``configs`` as one batched group and evaluate them.

    The schedule is the SB3 trainer's (:func:`taskexp.trainers.sb3.train`): ``ceil(steps / (E·T))``
    updates; a periodic evaluation before training and after every ``curve_every``-th rollout
    (before that rollout's update, as SB3's callback sees it); the final stochastic and
    deterministic evaluations from the seed stream ``seed + EVAL_SEED_OFFSET``.

    :param progress: called with the environment steps every run of the group has done, after every rollout.
    :param save_policy: add to each run's rows a last ``policy`` row carrying its agent's SB3-named state dict
        (``batched-state-dict``, :mod:`taskexp.agents.policies`; stored by the coordinating process).
    :param tensorboard: write each run's TensorBoard event log below this directory (one ``SummaryWriter`` per
        agent, SB3's scalar names: :mod:`taskexp.trainers.tensorboard`; the same rows with or without it).
    :return: one list of result rows per config, in order: two ``eval`` rows, ``curve``,
        ``train_curve`` and ``summary`` (``trainer: "batched"``, ``group_size``, ``batch_invariant``: trained by
        the batch-invariant trainer, whose numbers do not depend on the group, docs/batched.md § Batch
        invariance; ``wall_s`` is the group's).
    """
    tune_malloc()
    group = BatchedPPO(configs)
    first = configs[0]
    steps_per_update = group.copies * group.horizon
    updates = -(-first.steps // steps_per_update)
    curves: list[list[dict]] = [[] for _ in configs]
    train_curves: list[list[dict]] = [[] for _ in configs]
    discount = first.gamma ** np.arange(group.horizon)
    from taskexp.trainers import tensorboard as tb

    logs = tb.EventLogs(tensorboard, configs)

    def curve_point(steps: int) -> None:
        seeds = [config.seed + EVAL_SEED_OFFSET + steps for config in configs]
        for curve, result in zip(curves, group.evaluate(first.curve_episodes, False, seeds), strict=True):
            curve.append({"step": steps, **result.to_dict()})
        logs.write(steps, [tb.eval_scalars(curve[-1], group.horizon) for curve in curves])

    started = time.perf_counter()
    curve_point(0)
    for update in range(1, updates + 1):
        rollout = group.collect_rollout()
        episode_returns = rollout.env_rewards.astype(float).sum(0).mean(-1)  # (S,)
        episode_performance = np.einsum("t,tse->se", discount, rollout.env_rewards.astype(float)).mean(-1)
        for s, curve in enumerate(train_curves):
            curve.append({"step": (update - 1) * steps_per_update, "mean_return": float(episode_returns[s]),
                          "performance": float(episode_performance[s])})
        logs.write(update * steps_per_update, [tb.rollout_scalars(curve[-1]["mean_return"], curve[-1]["performance"],
                                                                  group.horizon) for curve in train_curves])
        if update % first.curve_every == 0:
            curve_point(update * steps_per_update)
        if progress:
            progress(update * steps_per_update)
        logs.write(update * steps_per_update, group.train(rollout, statistics=bool(logs)))
    wall = time.perf_counter() - started
    steps = updates * steps_per_update
    seeds = [config.seed + EVAL_SEED_OFFSET for config in configs]
    group.restart_evaluations()
    evaluations = [group.evaluate(first.eval_episodes, deterministic, seeds) for deterministic in (False, True)]
    group.close()
    logs.close()
    if save_policy:
        from taskexp.agents.policies import batched_artifact

        policies = [[("policy", batched_artifact(group.policy.sb3_state_dict(s), config))]
                    for s, config in enumerate(configs)]
    return [[("eval", evaluations[0][s].to_dict()), ("eval", evaluations[1][s].to_dict()),
             ("curve", curve_row(curves[s], episodes=first.curve_episodes)),
             ("train_curve", curve_row(train_curves[s], episodes=group.copies)), *group.result_rows(s),
             ("summary", {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "trainer": "batched",
                          "group_size": len(configs), "batch_invariant": True}), *(policies[s] if save_policy else [])]
            for s in range(len(configs))]
