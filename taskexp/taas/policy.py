"""SB3 actor-critic policies for the thesis experiments: TAAS and the PPO baseline.

* :class:`UniformInitPolicy`: SB3's stock diagonal-Gaussian :class:`ActorCriticPolicy` with
  the thesis network (Table A.8: 64 hidden ReLU units for policy and value network) and
  initialisation (all weights in ``[−0.1, 0.1]``, policy last-layer bias 0). ``--method ppo``.
* :class:`TAASPolicy`: the same networks with the Task-Space-Aware Action Sampling
  distribution of §4.5 (:class:`~taskexp.taas.distribution.TaskSpaceGaussian`).

Usage::

    PPO(TAASPolicy, env, policy_kwargs=dict(robot="planar4", observation="sincos",
                                            std=1.0, nsr=50.0, power=0.0))

Jacobian and gradients. The Jacobian is taken at the state the mean action leads to,
``J_p(q + Δt·μ_u)`` (§4.5: explore around the mean trajectory, not the current state). It is
computed with the robot's NumPy kinematics on the *detached* ``q + Δt μ_u`` (``Robot.step``,
i.e. with the action and joint limits applied), so **no gradient flows through J**:

* J is treated as a property of the local linearisation the noise is shaped by, not as a
  quantity the policy should learn to move; the policy gradient acts on ``μ_u`` through the
  residual ``u − μ_u`` and on the log standard deviations, exactly as for a plain Gaussian.
* PPO's probability ratio stays consistent: rollout and update evaluate the same function
  ``J(q + Δt μ_θ(s))`` of the current parameters (one code path, :meth:`TAASPolicy._distribution`),
  so at the first update epoch the ratio is exactly 1, and afterwards the new log-probability
  uses the Jacobian at the *new* mean, as the density of the new policy requires.
* Differentiating through the SVD (``∂U, ∂V`` contain ``1/(s_i² − s_j²)`` terms) is unstable
  near singular and near-degenerate configurations, which the planar arm visits constantly.

Action bounds: SB3 clips sampled actions to the Box bounds in the environment step; log
probabilities are of the unclipped actions (the same as SB3's own Gaussian).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, Literal, cast

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from taskexp.errors import TaskexpError
from taskexp.exploration.noise import TaskSpaceNoise, nsr_standard_deviations
from taskexp.robots import Robot, load
from taskexp.taas.distribution import TaskSpaceGaussian

ObservationKind = Literal["sincos", "angles"]

#: Table A.8: one hidden layer of 64 ReLU units for the policy and the value network.
THESIS_NET_ARCH: dict[str, list[int]] = {"pi": [64], "vf": [64]}
#: Table A.8: weights uniform in ``[−0.1, 0.1]``.
THESIS_INIT_UNIFORM = 0.1


def joint_angles(observation: torch.Tensor, n: int, kind: ObservationKind) -> torch.Tensor:
    """Joint angles ``q`` (shape ``(..., n)``) from an observation.

    :param kind: ``"sincos"``: ``obs[..., :n] = sin q``, ``obs[..., n:2n] = cos q`` (planar
        reaching, Table A.7), ``q = atan2(sin, cos)``; ``"angles"``: ``obs[..., :n] = q``.
    """
    if kind == "sincos":
        return torch.atan2(observation[..., :n], observation[..., n : 2 * n])
    if kind == "angles":
        return observation[..., :n]
    raise TaskexpError(f"unknown observation kind {kind!r}; choose 'sincos' or 'angles'")


class UniformInitPolicy(ActorCriticPolicy):
    """SB3's diagonal-Gaussian actor-critic with the thesis network and initialisation.

    Defaults follow Table A.8: ``net_arch=dict(pi=[64], vf=[64])``, ReLU, and
    ``init_uniform=0.1``: every ``nn.Linear`` weight and bias uniform in
    ``[−init_uniform, init_uniform]``, then the policy's last-layer (``action_net``) bias set
    to 0. (The thesis names "the last layer bias" explicitly, so the other biases are read as
    initialised like the weights.) ``init_uniform=None`` keeps SB3's orthogonal init.

    :param std: initial action standard deviation σ_old (``log_std_init = log std``);
        ``None`` keeps ``log_std_init``.
    :param init_uniform: bound of the uniform initialisation, or ``None``.
    :param ortho_init: SB3's orthogonal init; defaults to ``init_uniform is None``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        std: float | None = None,
        init_uniform: float | None = THESIS_INIT_UNIFORM,
        ortho_init: bool | None = None,
        **kwargs: Any,
    ):
        if std is not None:
            if std <= 0:
                raise TaskexpError(f"standard deviation must be positive, got {std}")
            kwargs["log_std_init"] = math.log(std)
        if init_uniform is not None and init_uniform <= 0:
            raise TaskexpError(f"init_uniform must be positive or None, got {init_uniform}")
        self.std = std
        self.init_uniform = init_uniform
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=dict(THESIS_NET_ARCH) if net_arch is None else net_arch,
            activation_fn=activation_fn,
            ortho_init=(init_uniform is None) if ortho_init is None else ortho_init,
            **kwargs,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)  # SB3 layers (and orthogonal init if enabled), optimizer
        self._uniform_init()

    def _ortho_init(self) -> None:
        """SB3's orthogonal initialisation (the gains of ``ActorCriticPolicy._build``)."""
        gains: dict[nn.Module, float] = {
            self.mlp_extractor: np.sqrt(2),
            self.action_net: 0.01,
            self.value_net: 1,
        }
        if self.share_features_extractor:
            gains[self.features_extractor] = np.sqrt(2)
        else:
            gains[self.pi_features_extractor] = np.sqrt(2)
            gains[self.vf_features_extractor] = np.sqrt(2)
        for module, gain in gains.items():
            module.apply(partial(self.init_weights, gain=gain))

    @torch.no_grad()
    def _uniform_init(self) -> None:
        """Table A.8 initialisation (no-op when ``init_uniform`` is ``None``)."""
        if self.init_uniform is None:
            return
        bound = self.init_uniform
        for module in self.modules():
            if isinstance(module, nn.Linear):
                module.weight.uniform_(-bound, bound)
                if module.bias is not None:
                    module.bias.uniform_(-bound, bound)
        last = self.action_net
        if isinstance(last, nn.Linear) and last.bias is not None:
            last.bias.zero_()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(std=self.std, init_uniform=self.init_uniform)
        return data


class TAASPolicy(UniformInitPolicy):
    """Actor-critic whose action distribution is TAAS (thesis §4.5, Fig. 4.3).

    The policy network outputs the mean action ``μ_u``; the noise is split into task space
    (``σ_v`` per task axis, learnable log std of shape ``(m,)``) and null space (one
    learnable scalar log ``σ₀``, absent at 100 % NSR), shaped by the Jacobian method of power
    p at ``J(q + Δt μ_u)``. Both are initialised from σ_old and the NSR with eq. 4.5
    (:func:`~taskexp.exploration.noise.nsr_standard_deviations`). With NSR 0 % and p = 0 it is
    exactly SB3's diagonal Gaussian with std σ_old (``Σ_u = σ² (J₀†J₀ + I − J₀†J₀) = σ² I``).

    ``forward``, ``evaluate_actions``, ``get_distribution`` and ``_predict`` all build the
    distribution with :meth:`_distribution`, so rollout and update share one code path.
    See the module docstring for why no gradient flows through the Jacobian.

    :param robot: robot registry name (:func:`taskexp.robots.load`) or a :class:`Robot`.
    :param observation: how joint angles are read from the observation (:func:`joint_angles`).
    :param std: σ_old, the joint-space standard deviation the NSR is relative to.
    :param nsr: Null Space Reduction in percent (100: no null-space noise).
    :param power: p of the Jacobian method (0: maximum-entropy method, −1: pseudo-inverse,
        1: transpose).
    :param kwargs: :class:`UniformInitPolicy` / :class:`ActorCriticPolicy` options
        (``net_arch``, ``activation_fn``, ``init_uniform``, ...). gSDE is not supported.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        robot: str | Robot = "planar4",
        observation: ObservationKind = "sincos",
        std: float = 1.0,
        nsr: float = 50.0,
        power: float = 0.0,
        **kwargs: Any,
    ):
        if kwargs.get("use_sde"):
            raise TaskexpError("TAASPolicy does not support gSDE (use_sde=True)")
        # Plain attributes may be set before nn.Module.__init__; _build (run by the base
        # constructor) needs them.
        self.robot_spec = robot
        self.robot: Robot = load(robot) if isinstance(robot, str) else robot
        self.observation = observation
        self.nsr = float(nsr)
        self.power = float(power)
        n, m = self.robot.n, self.robot.m
        self._check_spaces(observation_space, action_space, n, observation)
        self.initial_task_std, self.initial_null_std = nsr_standard_deviations(n, m, std, nsr)
        super().__init__(observation_space, action_space, lr_schedule, std=std, **kwargs)

    @staticmethod
    def _check_spaces(observation_space: spaces.Space, action_space: spaces.Space, n: int, kind: str) -> None:
        if not isinstance(action_space, spaces.Box) or action_space.shape != (n,):
            raise TaskexpError(f"TAAS needs a Box action space of shape ({n},), got {action_space}")
        needed = {"sincos": 2 * n, "angles": n}.get(kind)
        if needed is None:
            raise TaskexpError(f"unknown observation kind {kind!r}; choose 'sincos' or 'angles'")
        shape = getattr(observation_space, "shape", None)
        if not isinstance(observation_space, spaces.Box) or shape is None or len(shape) != 1 or shape[0] < needed:
            raise TaskexpError(f"observation {kind!r} needs a flat Box with at least {needed} entries, "
                               f"got {observation_space}")

    # ------------------------------------------------------------------ building
    def _build(self, lr_schedule: Schedule) -> None:
        """Policy/value networks, the TAAS log standard deviations and the optimizer."""
        self._build_mlp_extractor()
        self.action_net = nn.Linear(self.mlp_extractor.latent_dim_pi, self.robot.n)
        self.task_log_std = nn.Parameter(torch.full((self.robot.m,), math.log(self.initial_task_std)))
        if self.initial_null_std > 0:
            self.null_log_std: nn.Parameter | None = nn.Parameter(torch.tensor(math.log(self.initial_null_std)))
        else:
            self.register_parameter("null_log_std", None)
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        if self.ortho_init:
            self._ortho_init()
        self._uniform_init()
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(robot=self.robot_spec, observation=self.observation, nsr=self.nsr, power=self.power)
        return data

    # -------------------------------------------------------------- distribution
    @property
    def task_std(self) -> torch.Tensor:
        """Current ``σ_v`` per task axis, shape ``(m,)``."""
        return self.task_log_std.exp()

    @property
    def null_std(self) -> torch.Tensor | None:
        """Current ``σ₀`` (scalar), ``None`` at 100 % NSR."""
        return None if self.null_log_std is None else self.null_log_std.exp()

    def jacobian_at_mean(self, obs: torch.Tensor, mean_actions: torch.Tensor) -> torch.Tensor:
        """``J(q + Δt μ_u)`` (§4.5) in float64, shape ``(B, m, n)``, without gradient.

        ``q`` is decoded from ``obs``; the step uses :meth:`Robot.step` (action and joint limits).
        """
        q = joint_angles(obs.detach(), self.robot.n, self.observation)
        q_next = self.robot.step(q.cpu().double().numpy(), mean_actions.detach().cpu().double().numpy())
        return torch.as_tensor(self.robot.jacobian(q_next), device=mean_actions.device)

    def _distribution(self, obs: torch.Tensor, latent_pi: torch.Tensor) -> TaskSpaceGaussian:
        """The one place the TAAS distribution is built from (observation, actor latent)."""
        mean_actions = self.action_net(latent_pi)
        jacobian = self.jacobian_at_mean(obs, mean_actions)
        noise = TaskSpaceNoise(self.power, self.task_std, self.null_std)
        return cast(TaskSpaceGaussian, noise.distribution(mean_actions, jacobian))

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor):
        raise NotImplementedError("TAAS needs the observation for the Jacobian: use _distribution(obs, latent_pi)")

    def _latents(self, obs: PyTorchObs) -> tuple[torch.Tensor, torch.Tensor]:
        """Actor and critic latents (as in ``ActorCriticPolicy.forward``)."""
        features = self.extract_features(obs)
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return self.mlp_extractor.forward_actor(pi_features), self.mlp_extractor.forward_critic(vf_features)

    # ------------------------------------------------------------- SB3 interface
    def forward(self, obs: torch.Tensor,
                deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Actions, values and log-probabilities for a batch of observations (rollout)."""
        latent_pi, latent_vf = self._latents(obs)
        values = self.value_net(latent_vf)
        distribution = self._distribution(obs, latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob  # type: ignore[misc]

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor  # type: ignore[override]
                         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Values, log-probabilities and entropies (PPO update)."""
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._distribution(obs, latent_pi)
        return self.value_net(latent_vf), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs: torch.Tensor) -> TaskSpaceGaussian:  # type: ignore[override]
        features = BasePolicy.extract_features(self, obs, self.pi_features_extractor)
        return self._distribution(obs, self.mlp_extractor.forward_actor(features))

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:  # type: ignore[override]
        """A sample, or the mean action ``μ_u`` if ``deterministic``."""
        return self.get_distribution(observation).get_actions(deterministic=deterministic)
