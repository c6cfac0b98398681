"""Natively vectorized planar reaching for Stable-Baselines3 (thesis §4.6, Tables A.7 and A.8).

:class:`PlanarReachVecEnv` holds ``N`` independent copies of :class:`PlanarReachEnv` as numpy
arrays and steps them all at once. Copy ``i`` is exactly a ``PlanarReachEnv`` inside a 300-step
``TimeLimit`` reset with ``seed + i``: same observations, rewards and infos for the same actions,
auto-reset included. All copies start at ``t = 0`` and run in lock-step, so with ``num_envs=10``
and PPO's ``n_steps=300`` every rollout is exactly 10 full episodes (Table A.8).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from taskexp.envs import get_env_spec
from taskexp.envs.planar import (
    DEFAULT_ACTION_LIMIT,
    DEFAULT_CONTROL_DT,
    DEFAULT_GOAL_RADIUS,
    DEFAULT_LINK_LENGTHS,
    build_planar_arm,
    distance_to_goal,
    in_goal_reward,
    observe,
    planar_spaces,
    sample_trial,
    validated_goal_radius,
    validated_point,
    wrap_angles,
)
from taskexp.errors import TaskexpError

PLANAR_REACH_HORIZON = get_env_spec("planar-reach").horizon

# Per-copy state reachable through get_attr/set_attr, by the attribute name PlanarReachEnv uses.
_PER_COPY_ATTRIBUTES = {"goal": "goals", "q0": "initial_configurations", "q": "configurations"}


class PlanarReachVecEnv(VecEnv):
    """``num_envs`` planar reaching copies stepped as one batch (SB3 ``VecEnv`` API).

    Each copy has its own trial (goal, initial configuration) and its own random generator. At a
    reset with a pending seed (constructor ``seed``, :meth:`seed`, or PPO's ``seed``), copy ``i``
    draws its trial from ``seed + i`` exactly as ``PlanarReachEnv.reset(seed=seed + i)`` does; a
    reset without a pending seed restarts every copy's current trial. After ``horizon`` steps a
    copy is done (``TimeLimit.truncated`` is set, ``terminal_observation`` holds its last
    observation) and restarts its trial, or, with ``new_trial_each_episode=True``, draws the
    next trial from its generator (like ``PlanarReachEnv.reset(options={"new_trial": True})``).

    :param num_envs: number of copies.
    :param seed: seed of copy 0 (copy ``i`` gets ``seed + i``), used at the first reset;
        ``None`` draws fresh entropy.
    :param goal_radius: radius of the goal disc.
    :param link_lengths: link lengths of the arm.
    :param action_limit: symmetric joint-velocity limit in rad/s.
    :param control_dt: control period in s.
    :param fixed_goal: goal used for every trial instead of a random one.
    :param fixed_q0: initial configuration used for every trial instead of a random one.
    :param horizon: episode length (time limit) in steps.
    :param new_trial_each_episode: draw a new trial at every auto-reset instead of restarting it.
    """

    def __init__(
        self,
        num_envs: int,
        seed: int | None = None,
        goal_radius: float = DEFAULT_GOAL_RADIUS,
        link_lengths: Sequence[float] = DEFAULT_LINK_LENGTHS,
        action_limit: float = DEFAULT_ACTION_LIMIT,
        control_dt: float = DEFAULT_CONTROL_DT,
        fixed_goal: Sequence[float] | None = None,
        fixed_q0: Sequence[float] | None = None,
        horizon: int = PLANAR_REACH_HORIZON,
        new_trial_each_episode: bool = False,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise TaskexpError(f"num_envs must be a positive integer, got {num_envs!r}")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise TaskexpError(f"horizon must be a positive integer, got {horizon!r}")
        self.render_mode: str | None = None
        self.robot = build_planar_arm(link_lengths, action_limit, control_dt)
        self.goal_radius = validated_goal_radius(goal_radius)
        self.fixed_goal = None if fixed_goal is None else validated_point(fixed_goal, 2, "fixed_goal")
        self.fixed_q0 = None if fixed_q0 is None else wrap_angles(validated_point(fixed_q0, self.robot.n, "fixed_q0"))
        self.horizon = int(horizon)
        self.new_trial_each_episode = bool(new_trial_each_episode)
        observation_space, action_space = planar_spaces(self.robot)
        super().__init__(int(num_envs), observation_space, action_space)

        n = self.robot.n
        self.goals = np.zeros((self.num_envs, 2))
        self.initial_configurations = np.zeros((self.num_envs, n))
        self.configurations = np.zeros((self.num_envs, n))
        self.elapsed_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._has_trial = np.zeros(self.num_envs, dtype=bool)
        self._needs_reset = True
        self._actions: np.ndarray | None = None
        if seed is not None:
            self.seed(seed)

    # ---- trials -------------------------------------------------------------------------------

    def _start_trial(self, index: int) -> None:
        """Draw copy ``index``'s next trial from its generator (same draws as PlanarReachEnv.reset)."""
        rng = cast(np.random.Generator, self._rngs[index])  # (created by _reset_copy before the first trial)
        goal, initial_q = sample_trial(rng, self.robot)
        self.goals[index] = goal if self.fixed_goal is None else self.fixed_goal
        self.initial_configurations[index] = wrap_angles(initial_q) if self.fixed_q0 is None else self.fixed_q0
        self._has_trial[index] = True

    def _reset_copy(self, index: int, seed: int | None, options: dict[str, Any]) -> dict[str, Any]:
        """Reset one copy like ``PlanarReachEnv.reset(seed=seed, options=options)``; returns its info."""
        if seed is not None or self._rngs[index] is None:
            self._rngs[index], _ = seeding.np_random(seed)
        if seed is not None or not self._has_trial[index] or options.get("new_trial", False):
            self._start_trial(index)
        if options.get("goal") is not None:
            self.goals[index] = validated_point(options["goal"], 2, "options['goal']")
        if options.get("q0") is not None:
            self.initial_configurations[index] = wrap_angles(
                validated_point(options["q0"], self.robot.n, "options['q0']")
            )
        self.configurations[index] = self.initial_configurations[index]
        self.elapsed_steps[index] = 0
        return self._infos(np.array([index]))[0]

    # ---- VecEnv API ---------------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        """Reset every copy at ``t = 0``, using (then clearing) the pending seeds and options."""
        for index in range(self.num_envs):
            self.reset_infos[index] = self._reset_copy(index, self._seeds[index], self._options[index])
        self._reset_seeds()
        self._reset_options()
        self._needs_reset = False
        return observe(self.configurations)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs, self.robot.n)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all copies at once; done copies report their last observation and auto-reset."""
        if self._needs_reset:
            raise TaskexpError("PlanarReachVecEnv.step() called before reset()")
        if self._actions is None:
            raise TaskexpError("PlanarReachVecEnv.step_wait() called without step_async()")
        self.configurations = wrap_angles(self.robot.step(self.configurations, self._actions))
        self._actions = None
        self.elapsed_steps += 1
        observations = observe(self.configurations)
        ee_positions, distances = self._task_state()
        rewards = in_goal_reward(distances, self.goal_radius)
        dones = self.elapsed_steps >= self.horizon
        infos = self._info_dicts(self.configurations, self.goals, ee_positions, distances, truncated=dones)
        if dones.any():
            done_indices = np.flatnonzero(dones)
            for index in done_indices:
                infos[index]["terminal_observation"] = observations[index].copy()
                if self.new_trial_each_episode:
                    self._start_trial(int(index))
            self.configurations[done_indices] = self.initial_configurations[done_indices]
            self.elapsed_steps[done_indices] = 0
            observations[done_indices] = observe(self.configurations[done_indices])
            for index, reset_info in zip(done_indices, self._infos(done_indices), strict=True):
                self.reset_infos[index] = reset_info
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release (no processes, no renderer)."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per-copy ``goal``/``q0``/``q`` (copies of the rows), else the attribute shared by all copies."""
        target = list(self._get_indices(indices))
        if attr_name in _PER_COPY_ATTRIBUTES:
            rows = getattr(self, _PER_COPY_ATTRIBUTES[attr_name])
            return [rows[i].copy() for i in target]
        value = getattr(self, attr_name)  # AttributeError for unknown names, as has_attr expects
        return [value for _ in target]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set a per-copy ``goal``/``q0``/``q`` row, or an attribute shared by all copies (all indices only)."""
        target = list(self._get_indices(indices))
        if attr_name in _PER_COPY_ATTRIBUTES:
            rows = getattr(self, _PER_COPY_ATTRIBUTES[attr_name])
            size = 2 if attr_name == "goal" else self.robot.n
            point = validated_point(value, size, attr_name)
            rows[target] = wrap_angles(point) if attr_name != "goal" else point
            return
        if sorted(target) != list(range(self.num_envs)):
            raise TaskexpError(f"{attr_name!r} is shared by all copies of PlanarReachVecEnv; set it for all indices")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Supported per-copy methods: ``reset(seed=None, options=None)`` → ``(obs, info)`` and ``render()`` → None."""
        target = list(self._get_indices(indices))
        if method_name == "reset":
            seed, options = method_kwargs.get("seed"), method_kwargs.get("options") or {}
            results = []
            for index in target:
                info = self._reset_copy(index, seed, options)
                self.reset_infos[index] = info
                results.append((observe(self.configurations[index]), info))
            return results
        if method_name == "render":
            return [None for _ in target]
        raise TaskexpError(f"PlanarReachVecEnv has no per-copy method {method_name!r}; supported: reset, render")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """The copies are arrays, not wrapped Gymnasium environments."""
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Copy ``i`` draws a new trial from ``seed + i`` at the next :meth:`reset` (SB3 2.x semantics)."""
        return super().seed(seed)

    # ---- helpers ------------------------------------------------------------------------------

    def _task_state(self, indices: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """End-effector positions ``(k, 2)`` and their distances to the goals ``(k,)`` of ``indices`` (default: all)."""
        rows = slice(None) if indices is None else indices
        ee_positions = self.robot.fk(self.configurations[rows])
        return ee_positions, distance_to_goal(ee_positions, self.goals[rows])

    def _infos(self, indices: np.ndarray) -> list[dict[str, Any]]:
        """Info dicts of the copies ``indices`` in their current state."""
        ee_positions, distances = self._task_state(indices)
        return self._info_dicts(self.configurations[indices], self.goals[indices], ee_positions, distances)

    def _info_dicts(
        self,
        configurations: np.ndarray,
        goals: np.ndarray,
        ee_positions: np.ndarray,
        distances: np.ndarray,
        truncated: np.ndarray | None = None,
    ) -> list[dict[str, Any]]:
        """One info dict per row with the keys of ``PlanarReachEnv``'s info (arrays are fresh copies),
        plus SB3's ``TimeLimit.truncated`` where ``truncated`` is given (step infos).

        Building the list is the one per-copy Python loop of a step; the SB3 API asks for dicts.
        """
        configurations, goals = configurations.copy(), goals.copy()
        inside = (distances <= self.goal_radius).tolist()
        distance_values = distances.tolist()
        infos = [
            {
                "ee_position": ee_positions[k],
                "goal": goals[k],
                "q": configurations[k],
                "distance": distance_values[k],
                "in_goal": inside[k],
            }
            for k in range(len(configurations))
        ]
        if truncated is not None:
            for info, is_truncated in zip(infos, truncated.tolist(), strict=True):
                info["TimeLimit.truncated"] = is_truncated
        return infos

def make_planar_vec_env(num_envs: int, seed: int | None = None, **kwargs: Any) -> PlanarReachVecEnv:
    """``num_envs`` lock-step planar reaching copies; copy ``i`` runs the trial of ``seed + i``.

    ``kwargs`` go to :class:`PlanarReachVecEnv` (``goal_radius``, ``new_trial_each_episode``, ...).
    """
    return PlanarReachVecEnv(num_envs, seed=seed, **kwargs)
