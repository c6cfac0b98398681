"""The action distributions of the batched trainer, one learnable set per agent (leading agent axis).

* :class:`GaussianHead` (``ppo``): SB3's state-independent diagonal Gaussian.
* :class:`BiasedGaussianHead` (``tsb``): that Gaussian for the local residual plus each agent's bias policy
  ``φ(x|c)`` over the episode's task-space target (:class:`BiasEpisodes`: a rollout's samples, the bias ratio).
* :class:`ColoredGaussianHead` (``colored``): that Gaussian, sampled with each agent's colored noise: per copy
  and joint one sequence of spectrum ``1/f^β`` over the episode (:meth:`ColoredGaussianHead.episode_noise`).
* :class:`StateDependentHead` (``gsde``): SB3's gSDE (``StateDependentNoiseDistribution``, ``full_std``): the noise
  ``z(s)ᵀ E`` of the policy's last hidden features ``z(s)`` and an exploration matrix ``E`` per copy, held for
  ``sde_sample_freq`` steps (:class:`HeldNoise`).
* :class:`TaskSpaceHead` (``taas``): :class:`~taskexp.taas.distribution.TaskSpaceGaussian` (thesis §4.5)
  around the mean action, the Jacobian taken at ``q + Δt·μ`` without gradient; its kinematics and eSVD
  are :func:`task_kinematics`' (closed forms for the planar arm; for TIAGo a batch-last chain Jacobian,
  LAPACK in rollouts and a Jacobi eSVD in updates; all the same distribution as LAPACK's).

A head's interface: ``parameters()``, ``noise_dim``, ``features(obs)`` (what the distribution needs from
an observation besides μ, computed once per rollout step or update), ``distribution(features, mean,
update)``, ``sample(distribution, noise)``, ``log_prob``, ``entropy`` and ``sb3_parameters()``; a head with
``episode_noise(streams, copies, length)`` draws a horizon's noise itself (colored), the others get
standard-normal draws (:meth:`~taskexp.trainers.batched.run.BatchedPPO._noise`). A head with
``latent_features = True`` (gSDE) is given the policy network's last hidden features instead of ``features(obs)``
(:class:`~taskexp.trainers.batched.policy.BatchedPolicy`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, cast

import numpy as np
import torch

from taskexp.agents.config import RunConfig
from taskexp.errors import TaskexpError
from taskexp.trainers.batched.layers import stacked_linear

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.taas.policy import ObservationKind


def _resolved(value: str | None) -> str:
    """A method option the method always resolves (TSB: ``bias_init``)."""
    assert value is not None, "option not resolved by the method"
    return value


def _option(value: float | None) -> float:
    """A method option the method always resolves (TAAS: ``nsr``, ``power``)."""
    assert value is not None, "option not resolved by the method"
    return float(value)


class GaussianHead:
    """``ppo``: SB3's state-independent diagonal Gaussian ``N(μ, diag(σ²))``, one learnable
    ``log σ`` per joint and agent, initialised to ``log Std`` (thesis §3.1.4)."""

    #: Whether :meth:`distribution` takes the policy network's last hidden features (gSDE) as its ``features``.
    latent_features = False

    def __init__(self, configs: Sequence[RunConfig], robot):
        stds = torch.tensor([config.std for config in configs]).log()
        self.log_std = stds.view(-1, 1, 1).repeat(1, 1, robot.n).requires_grad_()
        self.noise_dim = robot.n

    def parameters(self) -> list[torch.Tensor]:
        return [self.log_std]

    def features(self, obs: torch.Tensor) -> torch.Tensor | None:
        """What the distribution needs from an observation besides μ: nothing."""
        return None

    def distribution(self, features: torch.Tensor | None, mean: torch.Tensor,
                     update: bool = False) -> torch.distributions.Normal:
        return torch.distributions.Normal(mean, self.log_std.exp(), validate_args=False)

    def sample(self, distribution: torch.distributions.Normal, noise: torch.Tensor) -> torch.Tensor:
        """``u = μ + σ ε`` for standard-normal ``ε``."""
        return distribution.loc + distribution.scale * noise

    @staticmethod
    def log_prob(distribution, actions: torch.Tensor) -> torch.Tensor:
        return distribution.log_prob(actions).sum(-1)

    @staticmethod
    def entropy(distribution) -> torch.Tensor:
        return distribution.entropy().sum(-1)

    def sb3_parameters(self) -> dict[str, torch.Tensor]:
        """SB3 state-dict name → tensor ``(S, ...)`` of this head's parameters."""
        return {"log_std": self.log_std[:, 0, :]}


class ColoredGaussianHead(GaussianHead):
    """``colored``: :class:`GaussianHead`'s ``N(μ, diag σ²)`` (the same parameters, log-probability and entropy),
    sampled ``u_t = μ(s_t) + σ ⊙ ε_t`` with colored noise (:mod:`taskexp.methods.colored`): for every agent, copy
    and joint, ``ε_1 … ε_T`` is one Gaussian sequence of the horizon's length with power spectrum ``1/f^β``
    (:func:`~taskexp.exploration.colored.colored_sequences`, unit variance per step), drawn at the episode's start.

    The log-probability is the per-step diagonal Gaussian density, ignoring the correlation between steps, as
    SB3's ``DiagGaussianDistribution.log_prob`` in :class:`~taskexp.methods.colored_sb3.ColoredGaussianDistribution`
    (Hollenstein et al., "Colored Noise in PPO", AAAI 2024). β is per agent (``config.beta``), like σ.
    """

    def __init__(self, configs: Sequence[RunConfig], robot):
        from taskexp.exploration.colored import check_beta

        super().__init__(configs, robot)
        self.betas = [check_beta(_option(config.beta)) for config in configs]

    def episode_noise(self, streams: Sequence[torch.Generator], copies: int, length: int) -> torch.Tensor:
        """One episode's noise ``ε`` of every agent's ``copies`` copies, time-major ``(length, S, copies, n)``.

        Agent s draws its ``(copies, n, length)`` sequences, in copy order, from a NumPy generator seeded by
        one draw of ``streams[s]`` (:func:`~taskexp.exploration.colored.torch_seeded_generator`): what
        :class:`~taskexp.methods.colored_sb3.ColoredNoiseVecEnv` draws at the episode start of ``copies``
        copies from torch's stream in the same state, so an agent's noise depends only on its own stream and
        β, never on its group. The sequences are cast to float32 as ``ColoredGaussianDistribution.sample`` does.

        :param streams: each agent's random stream (training: its ``noise`` stream; evaluations: the
            evaluation seed's).
        :param copies: environment copies per agent, each starting an episode now.
        :param length: ``T``, the steps of the episode (the horizon).
        """
        from taskexp.exploration.colored import colored_sequences, torch_seeded_generator

        sequences = [colored_sequences(beta, (copies, self.noise_dim, length), torch_seeded_generator(stream))
                     for beta, stream in zip(self.betas, streams, strict=True)]
        return torch.from_numpy(np.stack(sequences)).to(torch.float32).permute(3, 0, 1, 2).contiguous()


@dataclass
class HeldNoise:
    """gSDE's noise of one horizon: standard-normal exploration matrices, block ``k`` of ``every`` steps holding
    ``matrices[k]`` ``(S, copies, L, n)``; indexed by the step ``t`` as the other heads' noise tensors are."""

    matrices: torch.Tensor  # (K, S, copies, L, n)
    every: int
    length: int

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, t: int) -> torch.Tensor:
        return self.matrices[t // self.every]


class StateDependentNormal(torch.distributions.Normal):
    """gSDE's ``N(μ, diag v)`` of one batch, carrying the latent features ``z`` ``(S, B, L)`` and ``σ`` ``(S, L, n)``
    that its samples need (:meth:`StateDependentHead.sample`)."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, latent: torch.Tensor, std: torch.Tensor):
        super().__init__(loc, scale, validate_args=False)
        self.latent, self.std = latent, std


class StateDependentHead(GaussianHead):
    """``gsde``: SB3's ``StateDependentNoiseDistribution`` (``full_std=True``, no ``expln``, features not learned)
    for S agents. Agent s has ``log σ`` ``(L, n)`` (L the policy's hidden width), initialised to ``log Std``
    (SB3's ``log_std_init``). With ``z(s)`` the policy network's last hidden features, detached:

    * actions ``u = μ(s) + z(s)ᵀ (σ ⊙ ε)`` with one standard-normal ``ε`` ``(L, n)`` per copy, drawn at the
      episode's start and, with ``sde_sample_freq`` N > 0, every N steps (:meth:`episode_noise`);
    * log-probability and entropy of ``N(μ(s), diag v(s))``, ``v_j(s) = Σ_i z_i(s)² σ_ij² + 10⁻⁶`` (SB3's
      ``epsilon``), per step, as SB3's ``proba_distribution`` (:class:`GaussianHead`'s ``log_prob``, ``entropy``).

    The products are computed so that an agent's bits do not depend on its group (``v`` by
    :func:`~taskexp.trainers.batched.layers.stacked_linear`, the noise element-wise), not with SB3's ``mm``/``bmm``:
    the same values to rounding (tests/test_batched_gsde.py).
    """

    latent_features = True
    #: SB3's ``StateDependentNoiseDistribution.epsilon``, added to the variance.
    EPSILON = 1e-6

    def __init__(self, configs: Sequence[RunConfig], robot, latent: int):
        stds = torch.tensor([config.std for config in configs]).log()
        self.log_std = stds.view(-1, 1, 1).repeat(1, latent, robot.n).requires_grad_()
        self.noise_dim, self.latent = robot.n, latent
        every = configs[0].sde_sample_freq  # the group key holds it: one value per group
        assert every is not None, "option not resolved by the method"
        self.every = int(every)
        self._zeros = torch.zeros(len(configs), 1, robot.n)

    def distribution(self, features: torch.Tensor | None, mean: torch.Tensor,
                     update: bool = False) -> StateDependentNormal:
        """``N(μ, diag v)`` around ``mean`` ``(S, B, n)`` for the detached latent features ``(S, B, L)``."""

        assert features is not None, "gSDE needs the policy's latent features"
        std = self.log_std.exp()
        variance = stacked_linear(self._zeros, features.pow(2), std.pow(2))
        return StateDependentNormal(mean, torch.sqrt(variance + self.EPSILON), features, std)

    def sample(self, distribution: torch.distributions.Normal, noise: torch.Tensor) -> torch.Tensor:
        """``u = μ + zᵀ (σ ⊙ ε)`` for the copies' standard-normal matrices ``noise`` ``(S, B, L, n)`` (B copies)."""
        assert isinstance(distribution, StateDependentNormal)
        matrices = distribution.std.unsqueeze(1) * noise  # SB3: Normal(0, σ).rsample() = 0 + ε σ
        return distribution.loc + (distribution.latent.unsqueeze(-1) * matrices).sum(-2)

    def episode_noise(self, streams: Sequence[torch.Generator], copies: int, length: int) -> HeldNoise:
        """The exploration matrices of one episode of every agent's ``copies`` copies: per block of
        ``sde_sample_freq`` steps (the whole episode for -1) agent s draws from ``streams[s]`` what SB3's
        ``sample_weights(log σ, copies)`` draws from torch's stream, one ``(L, n)`` matrix (SB3's
        ``exploration_mat``, which SB3 uses for a single copy) and then the copies' ``(copies, L, n)``."""
        every = length if self.every < 1 else self.every
        shape = (self.latent, self.noise_dim)

        def draw(stream: torch.Generator) -> torch.Tensor:
            single = torch.randn(shape, generator=stream)
            batch = torch.randn((copies, *shape), generator=stream)
            return single.unsqueeze(0) if copies == 1 else batch

        blocks = -(-length // every)
        matrices = torch.stack([torch.stack([draw(stream) for stream in streams]) for _ in range(blocks)])
        return HeldNoise(matrices, every, length)

    def sb3_parameters(self) -> dict[str, torch.Tensor]:
        """SB3's ``log_std`` of gSDE is the whole ``(L, n)`` matrix."""
        return {"log_std": self.log_std}


@dataclass
class BiasEpisodes:
    """TSB: each agent's episodes of one rollout (one per copy), ``(S, E, ...)``: the bias samples ``x``, their
    contexts ``c`` (the goals) and ``log φ_old(x|c)`` (:class:`~taskexp.methods.tsb_sb3.TSBRolloutBuffer`)."""

    targets: torch.Tensor
    contexts: torch.Tensor
    old_log_prob: torch.Tensor

    def ratio(self, head: BiasedGaussianHead, episodes: torch.Tensor) -> torch.Tensor:
        """``ρ^φ = φ(x|c) / φ_old(x|c)`` of each sample's episode, ``(S, B)`` (as :meth:`TSBPPO.train`).

        :param episodes: each sample's episode (copy) index, ``(S, B)``.
        """
        log_prob = head.bias_distribution(self.contexts).log_prob(self.targets)
        return torch.exp(log_prob - self.old_log_prob).gather(1, episodes)


class BiasedGaussianHead(GaussianHead):
    """``tsb``: the local residual policy's Gaussian (:class:`GaussianHead`) plus each agent's bias policy
    ``φ(x|c) = N(x_prior + W (c − x_prior) + w₀, σ² I)`` (thesis §5.2.1,
    :class:`~taskexp.methods.tsb_sb3.TSBPolicy`): ``W`` and ``w₀`` start at 0, ``log σ`` at the prior's σ
    (:func:`~taskexp.methods.bias_init.bias_prior`, shared by the group: its runs agree in the prior's options).
    """

    def __init__(self, configs: Sequence[RunConfig], robot):
        from taskexp.methods.bias_init import bias_prior

        super().__init__(configs, robot)
        first, agents, m = configs[0], len(configs), robot.m
        prior = bias_prior(first.env_id, _resolved(first.bias_init), first.bias_sigma)
        self.prior_centre, self.initial_bias_std = np.asarray(prior.centre, dtype=float), float(prior.sigma)
        self.x_prior = torch.as_tensor(prior.centre, dtype=torch.float32).repeat(agents, 1)
        self.bias_weight = torch.zeros(agents, m, m, requires_grad=True)  # (out, in), as nn.Linear's
        self.bias_offset = torch.zeros(agents, 1, m, requires_grad=True)
        self.bias_log_std = torch.full((agents, 1), math.log(prior.sigma), requires_grad=True)

    def parameters(self) -> list[torch.Tensor]:
        return super().parameters() + [self.bias_weight, self.bias_offset, self.bias_log_std]

    def bias_distribution(self, contexts: torch.Tensor):
        """``φ_θ2(·|c)`` of contexts ``(S, E, m)``: an :class:`~taskexp.methods.tsb_sb3.IsotropicGaussian` with
        mean ``x_prior + W (c − x_prior) + w₀`` ``(S, E, m)`` and each agent's ``log σ`` ``(S, 1)``."""
        from taskexp.methods.tsb_sb3 import IsotropicGaussian

        prior = self.x_prior.unsqueeze(1)
        mean = prior + torch.baddbmm(self.bias_offset, contexts - prior, self.bias_weight.transpose(1, 2))
        return IsotropicGaussian(mean, self.bias_log_std)

    def sample_episodes(self, contexts: torch.Tensor, noise: torch.Tensor | None) -> BiasEpisodes:
        """Bias samples ``x = μ(c) + σ ε`` for standard-normal ``noise`` ``(S, E, m)`` (each agent's own draws),
        or ``μ(c)`` for ``noise=None`` (deterministic evaluation), with their log-densities."""
        with torch.no_grad():
            distribution = self.bias_distribution(contexts)
            targets = distribution.mean if noise is None else \
                distribution.mean + self.bias_log_std.exp().unsqueeze(-1) * noise
            return BiasEpisodes(targets, contexts, distribution.log_prob(targets))

    def sb3_parameters(self) -> dict[str, torch.Tensor]:
        bias = {"bias_net.weight": self.bias_weight, "bias_net.bias": self.bias_offset[:, 0],
                "bias_log_std": self.bias_log_std[:, 0], "x_prior": self.x_prior}
        return {**super().sb3_parameters(), **bias}


def _lapack_esvd(jacobian: torch.Tensor, singular_floor: float, dtype: torch.dtype | None = None):
    """:func:`~taskexp.kinematics.jacobian_methods.esvd` (LAPACK) with the results in ``dtype``."""
    from taskexp.kinematics.jacobian_methods import esvd

    return tuple(x if dtype is None else x.to(dtype) for x in esvd(jacobian, singular_floor))


def task_kinematics(robot) -> tuple[Callable, Callable, Callable]:
    """``(J, rollout eSVD, update eSVD)`` of a robot for TAAS: its Jacobian on float64 torch tensors
    ``(..., n) → (..., m, n)`` and two eSVDs with the contract of
    :func:`~taskexp.kinematics.jacobian_methods.esvd` (plus ``dtype`` of the results).

    * planar task space (``m = 2``): the robot's own closed-form Jacobian and the closed-form
      :func:`~taskexp.kinematics.two_row_svd.two_row_esvd` everywhere;
    * a URDF chain (TIAGo, ``m = 3``): :class:`~taskexp.kinematics.batch_last.ChainJacobian`, LAPACK for a
      rollout step's few hundred Jacobians (faster there: the Jacobi eSVD's ~400 kernels cost a fixed
      ~3 ms) and :func:`~taskexp.kinematics.batch_last.jacobi_esvd` for an update's thousands (2–3× faster
      than LAPACK there). Both are the same distribution (densities and entropies agree to rounding;
      tested), so the choice depends only on the phase, never on the group.
    """
    from taskexp.kinematics.batch_last import ChainJacobian, jacobi_esvd
    from taskexp.kinematics.two_row_svd import two_row_esvd
    from taskexp.robots.urdf import UrdfRobot

    if robot.m == 2:
        return robot.jacobian, two_row_esvd, two_row_esvd
    jacobian = ChainJacobian(robot.chain) if isinstance(robot, UrdfRobot) else robot.jacobian
    return jacobian, _lapack_esvd, jacobi_esvd


class TaskSpaceHead:
    """``taas``: :class:`~taskexp.taas.distribution.TaskSpaceGaussian` (thesis §4.5) with one
    learnable ``log σ_v`` per task axis and one ``log σ₀`` per agent (absent at 100 % NSR),
    initialised from Std and NSR with eq. 4.5; the Jacobian is taken at ``q + Δt μ`` without
    gradient (:meth:`~taskexp.taas.policy.TAASPolicy.jacobian_at_mean`)."""

    def __init__(self, configs: Sequence[RunConfig], robot, observation: str):
        from taskexp.exploration.noise import nsr_standard_deviations

        stds = [nsr_standard_deviations(robot.n, robot.m, config.std, _option(config.nsr)) for config in configs]
        self.robot, self.observation, self.power = robot, observation, _option(configs[0].power)
        self.task_log_std = torch.tensor([task for task, _ in stds]).log().view(-1, 1, 1).repeat(1, 1, robot.m)
        self.task_log_std.requires_grad_()
        self.null_log_std = None if stds[0][1] == 0 else torch.tensor([null for _, null in stds]).log().view(-1, 1)
        if self.null_log_std is not None:
            self.null_log_std.requires_grad_()
        self.null_dim = robot.n - min(robot.m, robot.n) if self.null_log_std is not None else 0
        self.noise_dim = robot.m + self.null_dim
        self.jacobian, self.rollout_esvd, self.update_esvd = task_kinematics(robot)

    #: As :attr:`GaussianHead.latent_features`: the joint angles are its features, not the latent ones.
    latent_features = False

    def parameters(self) -> list[torch.Tensor]:
        return [self.task_log_std] + ([self.null_log_std] if self.null_log_std is not None else [])

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """The joint angles ``q`` (float64) decoded from observations, as :meth:`TAASPolicy.jacobian_at_mean`
        decodes them (computed once per rollout step and once per update, not per minibatch)."""
        from taskexp.taas.policy import joint_angles

        kind = cast("ObservationKind", self.observation)
        return joint_angles(obs.detach(), self.robot.n, kind).double()

    def jacobian_at_mean(self, q: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """``J(q + Δt μ)`` in float64, without gradient (as :meth:`TAASPolicy.jacobian_at_mean`;
        the Jacobian itself evaluated on torch tensors, :func:`task_kinematics`)."""
        return self.jacobian(torch.from_numpy(self.robot.step(q.numpy(), mean.detach().double().numpy())))

    def distribution(self, q: torch.Tensor | None, mean: torch.Tensor, update: bool = False):
        """The TAAS distribution around ``mean``.

        :param update: for a PPO update's minibatch (thousands of Jacobians at once) rather than
            a rollout step; only chooses how the eSVD is computed (:func:`task_kinematics`).
        """
        from taskexp.taas.distribution import TaskSpaceGaussian

        assert q is not None, "TAAS needs the joint angles (features)"

        null_std = None if self.null_log_std is None else self.null_log_std.exp()
        decomposition = self.update_esvd if update else self.rollout_esvd
        return TaskSpaceGaussian(mean, self.jacobian_at_mean(q, mean), self.task_log_std.exp(), null_std,
                                 self.power, decomposition=partial(decomposition, dtype=mean.dtype))

    def sample(self, distribution, noise: torch.Tensor) -> torch.Tensor:
        """``u = μ + J_p† σ_v ε_v + V R σ₀ ε₀`` for standard-normal ``ε = (ε_v, ε₀)``."""
        m = self.robot.m
        return distribution.transform(noise[..., :m], noise[..., m:] if self.null_dim else None)

    @staticmethod
    def log_prob(distribution, actions: torch.Tensor) -> torch.Tensor:
        return distribution.log_prob(actions)

    @staticmethod
    def entropy(distribution) -> torch.Tensor:
        return distribution.entropy()

    def sb3_parameters(self) -> dict[str, torch.Tensor]:
        names = {"task_log_std": self.task_log_std[:, 0, :]}
        if self.null_log_std is not None:
            names["null_log_std"] = self.null_log_std[:, 0]
        return names


#: :attr:`~taskexp.methods.base.Method.batched_head` of ``colored`` (:class:`ColoredGaussianHead`).
COLORED_HEAD = "gaussian-colored"
#: ... and of ``gsde`` (:class:`StateDependentHead`).
SDE_HEAD = "gaussian-sde"

#: Any head of this module.
Head = GaussianHead | TaskSpaceHead
#: The heads that draw a horizon's noise themselves, one episode per copy (``episode_noise``).
EpisodeNoiseHead = ColoredGaussianHead | StateDependentHead


def make_head(configs: Sequence[RunConfig], robot, observation: str, latent: int) -> Head:
    """The action distribution the group's method declares (:attr:`~taskexp.methods.base.Method.batched_head`).

    :param latent: the width of the policy network's last hidden layer (gSDE's features).
    """
    from taskexp.methods import get_method

    head = get_method(configs[0].method).batched_head
    if head == "gaussian":
        return GaussianHead(configs, robot)
    if head == COLORED_HEAD:
        return ColoredGaussianHead(configs, robot)
    if head == "gaussian-bias":
        return BiasedGaussianHead(configs, robot)
    if head == "task-space":
        return TaskSpaceHead(configs, robot, observation)
    if head == SDE_HEAD:
        return StateDependentHead(configs, robot, latent)
    raise TaskexpError(f"the batched trainer has no action distribution for method {configs[0].method}")
