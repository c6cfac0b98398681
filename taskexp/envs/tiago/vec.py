"""Natively vectorised TIAGo tasks for Stable-Baselines3 (thesis §4.6, §5.3).

:class:`TiagoVecEnv` steps ``N`` copies of a TIAGo task in lock-step as one batch: one
PyBullet (or MuJoCo) world per copy, driven together by the backend's ``drive``
(:func:`taskexp.envs.tiago.sim.drive`, :func:`taskexp.envs.tiago.mujoco_sim.drive`: the motor
targets of all copies clipped at once), then the end-effector positions of all copies from one
batched URDF forward-kinematics call, batched distances, rewards and observations, and the
time limit counted here. There is no per-copy Gymnasium wrapper (``TimeLimit``,
``OrderEnforcing``, the passive checker) and no ``DummyVecEnv`` buffer copying.

Copy ``i`` is the task environment ``envs[i]`` inside a ``TimeLimit`` of ``horizon`` steps in
a ``DummyVecEnv``: the same observations, rewards, dones and info keys for the same actions
(``TimeLimit.truncated`` on every step, ``terminal_observation`` on the last one), with the
same auto-reset through ``envs[i].reset()``, so the task's episode semantics hold unchanged
(tested). The end-effector position in ``info`` comes from the URDF kinematics instead of
PyBullet's link state (both agree to ~1e-15 m, tested); on MuJoCo from the sites that the native
servo's batch computes at the new state (:func:`taskexp.envs.tiago.mujoco_sim.end_effectors`; equal
to the URDF kinematics within 1e-6 m, tested).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from taskexp.envs.tiago.base import TiagoEnv, goal_distances
from taskexp.errors import TaskexpError


class TiagoVecEnv(VecEnv):
    """Lock-step copies of one TIAGo task, stepped as a batch (SB3 ``VecEnv`` API).

    :param envs: the copies (unwrapped task environments of one class and settings); each
        keeps its own PyBullet world and random generator. The vector environment owns them
        (``close`` closes them).
    :param horizon: episode length in control steps (time limit).
    """

    def __init__(self, envs: Sequence[TiagoEnv], horizon: int):
        envs = list(envs)
        if not envs:
            raise TaskexpError("TiagoVecEnv needs at least one environment")
        first = envs[0]
        if any(type(env) is not type(first) or env.physics != first.physics or env.sim.physics != first.sim.physics
               or env.goal_radius != first.goal_radius for env in envs):
            raise TaskexpError("TiagoVecEnv needs copies of one task with the same settings")
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise TaskexpError(f"horizon must be a positive integer, got {horizon!r}")
        self.envs = envs
        self.sims = [env.sim for env in envs]
        self._drive = first.drive  # the backend's lock-step drive (PyBullet or MuJoCo)
        self._end_effectors = self._urdf_end_effectors
        if first.physics == "mujoco":  # MuJoCo's sites, computed by the drive at the new state
            from taskexp.envs.tiago.mujoco_sim import end_effectors

            self._end_effectors = end_effectors
        self.robot = first.robot
        self.goal_radius = first.goal_radius
        self.horizon = int(horizon)
        self.render_mode = first.render_mode
        super().__init__(len(envs), first.observation_space, first.action_space)
        self.goals = np.array([env.goal for env in envs], dtype=float)
        self.elapsed_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None
        self._needs_reset = True

    # ---- VecEnv API ---------------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        """Reset every copy with its pending seed and options (then cleared), as ``DummyVecEnv`` does."""
        observations = []
        for index, env in enumerate(self.envs):
            options = {"options": self._options[index]} if self._options[index] else {}
            observation, self.reset_infos[index] = env.reset(seed=self._seeds[index], **options)
            observations.append(observation)
            self.goals[index] = env.goal
        self._reset_seeds()
        self._reset_options()
        self.elapsed_steps[:] = 0
        self._needs_reset = False
        return np.stack(observations)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs, self.robot.n)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all copies at once; copies at the time limit report their last observation and reset."""
        if self._needs_reset:
            raise TaskexpError("TiagoVecEnv.step() called before reset()")
        if self._actions is None:
            raise TaskexpError("TiagoVecEnv.step_wait() called without step_async()")
        q = self._drive(self.sims, self._actions)
        self._actions = None
        ee_positions = self._end_effectors(self.sims, q)
        distances = goal_distances(ee_positions, self.goals)
        inside = distances <= self.goal_radius
        observations = self.envs[0].observe(q, self.goals)
        self.elapsed_steps += 1
        dones = self.elapsed_steps >= self.horizon
        goals = self.goals.copy()
        infos = [{"ee_position": ee, "goal": goal, "q": angles, "distance": distance, "in_goal": in_goal,
                  "TimeLimit.truncated": done}
                 for ee, goal, angles, distance, in_goal, done in zip(
                     ee_positions, goals, q, distances.tolist(), inside.tolist(), dones.tolist(), strict=True)]
        for index in np.flatnonzero(dones):
            infos[index]["terminal_observation"] = observations[index].copy()
            observations[index], self.reset_infos[index] = self.envs[index].reset()
            self.goals[index] = self.envs[index].goal
            self.elapsed_steps[index] = 0
        return observations, inside.astype(np.float32), dones, infos

    def _urdf_end_effectors(self, sims: Sequence[Any], q: np.ndarray) -> np.ndarray:
        """End-effector positions of joint angles ``q`` from the URDF kinematics (``sims`` unused).

        :param sims: the simulated worlds (the signature of :func:`~taskexp.envs.tiago.mujoco_sim.end_effectors`).
        :param q: joint angles, shape ``(N, 7)``.
        """
        return self.robot.fk(q)

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() for env in self.envs]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of each copy (e.g. ``robot``, ``goal``, ``sim``)."""
        return [getattr(self.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method of each copy. A per-copy ``reset`` also restarts that copy's time limit."""
        results = []
        for i in self._get_indices(indices):
            results.append(getattr(self.envs[i], method_name)(*method_args, **method_kwargs))
            if method_name == "reset":
                self.goals[i] = self.envs[i].goal
                self.elapsed_steps[i] = 0
                self.reset_infos[i] = results[-1][1]
        return results

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """The copies are bare task environments."""
        return [False for _ in self._get_indices(indices)]


def tiago_vec_env(env_class: type[TiagoEnv], copy_seeds: Sequence[int], horizon: int, **kwargs: Any) -> TiagoVecEnv:
    """Copies of ``env_class`` (``kwargs`` go to its constructor), copy ``i`` reset once with
    ``copy_seeds[i]`` at construction; later resets without a seed continue from there (the
    reaching trial restarts, the shelf draws its next episode), as in a ``DummyVecEnv`` of
    seeded single environments."""
    envs = []
    for seed in copy_seeds:
        env = env_class(**kwargs)
        env.reset(seed=int(seed))
        envs.append(env)
    return TiagoVecEnv(envs, horizon)
