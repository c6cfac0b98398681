"""What RRL and TSB share: the residual environment ``u = a + b`` and the local policy (thesis §2.3, §5.2).

* :class:`ResidualVecEnv` wraps a vectorised environment. Each copy has a task-space target
  ``x`` for its current episode (RRL: the goal; TSB: the bias sample drawn once per episode),
  and every control step the wrapper computes the bias action
  ``b = J_0(q)† d(x, q)`` (:func:`taskexp.methods.controller.base_action`) from the current joint
  angles, executes ``u = clip(a + b)`` and shows the policy ``[observation, b]`` (spec [T4]:
  the local policy "observes the full state and the bias").
* :class:`ResidualPolicy` is the local (residual) policy: the thesis network and
  initialisation (:class:`~taskexp.taas.policy.UniformInitPolicy`), the actor reading
  ``[observation, b]`` and the critic only the environment's observation ``[q, c]`` (spec A1).

Action bounds: the residual's box is the environment's widened by G (the gain, 1 in the thesis) on
every joint (``|b_i| ≤ ‖G·b‖ ≤ G``), so SB3's clipping of ``a`` to that box never changes ``clip(a + b)``: the executed
action is exactly ``a + b`` clipped to the action limits (spec A9), and log-probabilities are
those of the unclipped residual.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import MlpExtractor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn
from torch import nn

from taskexp.errors import TaskexpError
from taskexp.methods.controller import MAX_DIRECTION_NORM, base_action
from taskexp.taas.policy import UniformInitPolicy, joint_angles

#: Maps the contexts ``c`` (goals) of the copies starting an episode, shape ``(k, m)``, to their targets ``x``.
TargetFn = Callable[[np.ndarray], np.ndarray]


class ResidualVecEnv(VecEnvWrapper):
    """``u = a + J_0(q)† d(x, q)`` on every copy of a vectorised environment; observation ``[obs, b]``.

    At the start of every episode of a copy (reset or auto-reset) its context ``c`` is read
    from the environment (``get_attr("goal")``) and its target ``x`` is set by ``targets``
    (:meth:`goal_targets` for RRL; TSB's evaluation draws ``x ~ φ(·|c)`` or uses ``μ(c)``).
    With ``targets=None`` the target must be given by :meth:`retarget` before the copy's
    first step (TSB training: the algorithm draws ``x`` at the start of every rollout, with
    the policy of that rollout); stepping a copy whose target is missing is an error, which
    is how a rollout that is not exactly one episode per copy is caught.

    :param venv: the environment's vectorised copies (Box observations whose joint angles
        are read with :func:`~taskexp.taas.policy.joint_angles`).
    :param robot: the robot model of the environment (``fk``, ``jacobian``, ``action_limits``).
    :param observation_kind: ``"sincos"`` or ``"angles"`` (:attr:`EnvSpec.observation`).
    :param targets: the target rule for new episodes, or ``None`` (see above).
    :param gain: G of ``u = a + G·b`` and of the observed ``G·b`` (the thesis: 1; ``--controller-gain``).
    """

    def __init__(self, venv: VecEnv, robot, observation_kind: str, targets: TargetFn | None = None,
                 gain: float = 1.0):
        inner = venv.observation_space
        if not isinstance(inner, spaces.Box) or len(inner.shape) != 1:
            raise TaskexpError(f"residual methods need a flat Box observation, got {inner}")
        n = robot.n
        limit = np.ones(n, dtype=np.float32) * MAX_DIRECTION_NORM * gain  # |b_i| <= ‖b‖ = G‖d‖ <= G
        observation_space = spaces.Box(np.concatenate([inner.low, -limit]), np.concatenate([inner.high, limit]),
                                       dtype=np.float32)
        action_limits = np.asarray(robot.action_limits, dtype=np.float32)
        action_space = spaces.Box(-(action_limits + limit), action_limits + limit, dtype=np.float32)
        super().__init__(venv, observation_space=observation_space, action_space=action_space)
        self.robot = robot
        self.gain = float(gain)
        self.observation_kind = observation_kind
        self.target_fn = targets
        self.action_limits = np.asarray(robot.action_limits, dtype=float)
        m = robot.m
        self.contexts = np.zeros((self.num_envs, m))
        self.targets = np.zeros((self.num_envs, m))
        self.missing = np.ones(self.num_envs, dtype=bool)
        self.elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self.executed_actions: np.ndarray | None = None
        self._observation: np.ndarray | None = None
        self._q: np.ndarray | None = None
        self._bias: np.ndarray | None = None

    @classmethod
    def for_run(cls, venv: VecEnv, config, targets: TargetFn | None) -> ResidualVecEnv:
        """The wrapper for a run's environment (robot from the copies, observation kind from the :class:`EnvSpec`)."""
        from taskexp.envs import get_env_spec

        gain = 1.0 if config.controller_gain is None else config.controller_gain
        return cls(venv, venv.get_attr("robot")[0], get_env_spec(config.env).observation, targets, gain)

    @staticmethod
    def goal_targets(contexts: np.ndarray) -> np.ndarray:
        """RRL's target rule: ``x = c``, the true goal."""
        return contexts

    # ------------------------------------------------------------------ episodes
    @property
    def at_episode_start(self) -> bool:
        """Whether every copy is at the first step of an episode."""
        return bool(np.all(self.elapsed == 0))

    def _start_episodes(self, indices: np.ndarray) -> None:
        """Read the contexts of copies starting an episode and set their targets (or mark them missing)."""
        self.contexts[indices] = np.asarray(self.venv.get_attr("goal", indices.tolist()), dtype=float)
        self.elapsed[indices] = 0
        if self.target_fn is None:
            self.missing[indices] = True
        else:
            self.targets[indices] = self.target_fn(self.contexts[indices].copy())
            self.missing[indices] = False

    def retarget(self, targets: np.ndarray) -> np.ndarray:
        """Set every copy's target ``x`` (all at an episode start) and return the observation with the new ``b``."""
        if not self.at_episode_start:
            raise TaskexpError("bias targets can only be set when every copy starts an episode")
        self.targets[:] = np.asarray(targets, dtype=float)
        self.missing[:] = False
        if self._observation is None:
            raise TaskexpError("reset the environment before setting bias targets")
        return self._observe(self._observation)

    def _joint_angles(self, observation: np.ndarray) -> np.ndarray:
        as_tensor = torch.from_numpy(np.asarray(observation, dtype=np.float64))
        return joint_angles(as_tensor, self.robot.n, self.observation_kind).numpy()  # type: ignore[arg-type]

    def _observe(self, observation: np.ndarray) -> np.ndarray:
        """``[obs, b]`` for the copies' current observation, remembering ``q`` and ``b`` for the next step."""
        self._observation = observation
        self._q = self._joint_angles(observation)
        self._bias = self.gain * base_action(self.robot, self._q, self.targets)
        return np.concatenate([observation, self._bias], axis=-1).astype(np.float32)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> VecEnvObs:
        observation = self.venv.reset()
        self._start_episodes(np.arange(self.num_envs))
        return self._observe(np.asarray(observation))

    def step_async(self, actions: np.ndarray) -> None:
        """Execute ``u = clip(a + b)`` with the bias of the current configuration (``a``: the residual)."""
        if self.missing.any():
            raise TaskexpError("a copy started an episode without a bias target: TSB rollouts must hold exactly "
                               "one episode per copy (n_steps = horizon, all copies starting together)")
        residual = np.asarray(actions, dtype=float).reshape(self.num_envs, self.robot.n)
        self.executed_actions = np.clip(residual + self._bias, -self.action_limits, self.action_limits)
        self.venv.step_async(self.executed_actions)

    def step_wait(self) -> VecEnvStepReturn:
        observation, rewards, dones, infos = self.venv.step_wait()
        self.elapsed += 1
        done = np.flatnonzero(dones)
        if done.size:
            finished = [i for i in done if infos[i].get("terminal_observation") is not None]
            if finished:  # the last observation of an episode, with the bias of that episode's target
                last = np.stack([infos[i]["terminal_observation"] for i in finished])
                bias = self.gain * base_action(self.robot, self._joint_angles(last), self.targets[finished])
                for i, row in zip(finished, np.concatenate([last, bias], axis=-1).astype(np.float32), strict=True):
                    infos[i]["terminal_observation"] = row
            self._start_episodes(done)
        return self._observe(np.asarray(observation)), rewards, dones, infos


class EnvObservationCritic(MlpExtractor):
    """SB3's MLP extractor whose value network reads only the first ``critic_inputs`` features.

    The actor sees ``[q, c, b]``; the critic ``V(q, c)`` (spec A1: with ``b`` — a function of the
    episode's bias sample ``x`` — in its input, the advantage would average to zero given ``x``
    and the bias ratio would get no learning signal).
    """

    def __init__(self, feature_dim: int, net_arch, activation_fn: type[nn.Module], critic_inputs: int,
                 device: torch.device | str = "auto"):
        super().__init__(feature_dim, net_arch, activation_fn, device)
        critic = MlpExtractor(critic_inputs, net_arch, activation_fn, device)
        self.value_net, self.latent_dim_vf = critic.value_net, critic.latent_dim_vf
        self.critic_inputs = critic_inputs

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features[..., : self.critic_inputs])


class ResidualPolicy(UniformInitPolicy):
    """The local (residual) policy of RRL and TSB: ``a ~ N(μ_θ(q, c, b), diag(σ²))`` (spec [T4]).

    Observations are :class:`ResidualVecEnv`'s ``[obs, b]`` (``b`` the last ``n`` entries);
    the critic reads ``obs`` only (:class:`EnvObservationCritic`). Everything else is
    :class:`~taskexp.taas.policy.UniformInitPolicy` (Table A.8 initialisation, σ initialised to Std).
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule, **kwargs: Any):
        if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Box):
            raise TaskexpError("residual policies need Box observation and action spaces")
        self.critic_inputs = int(observation_space.shape[0] - action_space.shape[0])
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = EnvObservationCritic(self.features_dim, self.net_arch, self.activation_fn,
                                                  self.critic_inputs, self.device)
