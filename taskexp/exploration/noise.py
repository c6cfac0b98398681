"""Gaussian action-noise models for local exploration (thesis §4.1–4.5).

* :class:`JointSpaceNoise`: isotropic joint-space noise ``u ~ N(0, σ² I_n)``.
* :class:`TaskSpaceNoise`: task-space noise through a Jacobian method of power p plus
  optional null-space noise (the TAAS split of §4.4–4.5)::

      u = J_p† v + (I − J_p† J_p) u₀,   v ~ N(0, σ_v² I_m),  u₀ ~ N(0, σ₀² I_n)

  With ``null_std = 0`` it is the pure Jacobian method of power p applied to isotropic
  task-space noise; with ``power = 0`` it is joint-space sampling with Null Space Reduction.

Both give their action covariance in closed form, so the linearised task-space entropy
``H(N(0, Δt² J Σ_u Jᵀ))`` is computed the same way for every method, and both give the torch
distribution learning scores actions with (:meth:`ActionNoise.distribution`): one model serves the
entropy measurement and learning (the registry :mod:`taskexp.exploration.models`).
"""

from __future__ import annotations

import numbers
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.exploration.limits import NSR, POWER, Limit
from taskexp.kinematics import JacobianMethod

if TYPE_CHECKING:  # pragma: no cover
    import torch
    from torch.distributions import Distribution

NORM_SCALINGS = ("mean", "per-config")


class ActionNoise(ABC):
    """Zero-mean Gaussian action noise whose law may depend on the Jacobian: a noise model.

    :cvar limits: the limits of the model's options (:mod:`taskexp.exploration.limits`), by option name.
    """

    limits: ClassVar[dict[str, Limit]] = {}

    @abstractmethod
    def sample(self, jacobian: np.ndarray, rng: np.random.Generator, num_samples: int) -> np.ndarray:
        """Draw ``num_samples`` actions per Jacobian: shape ``(..., num_samples, n)``."""

    @abstractmethod
    def covariance(self, jacobian: np.ndarray) -> np.ndarray:
        """Action covariance ``Σ_u`` per Jacobian: shape ``(..., n, n)``."""

    @abstractmethod
    def distribution(self, mean: torch.Tensor, jacobian: torch.Tensor | None = None) -> Distribution:
        """The torch distribution of one action ``μ + u`` (what learning samples and scores).

        :param mean: the mean action ``μ``, shape ``(B, n)``.
        :param jacobian: ``J`` at which the noise is drawn, shape ``(B, m, n)`` (float64 recommended);
            unused by models that do not depend on it.
        :return: a distribution with batch shape ``(B,)`` and event shape ``(n,)`` whose law is
            ``N(μ, Σ_u)`` with :meth:`covariance` (``tests/test_noise_models.py``).
        """

    @classmethod
    def check_options(cls, options: dict[str, Any]) -> dict[str, float]:
        """The options that have a limit, as floats; a one-line :class:`ConfigError` for a value outside it."""
        return {name: limit.check(options[name]) for name, limit in cls.limits.items() if name in options}

    def mean_squared_norm(self, jacobian: np.ndarray) -> np.ndarray:
        """``E‖u‖² = Tr Σ_u`` (§4.1)."""
        return np.trace(self.covariance(jacobian), axis1=-2, axis2=-1)


@dataclass
class JointSpaceNoise(ActionNoise):
    """Isotropic joint-space noise with standard deviation ``std`` on every joint."""

    std: float

    def sample(self, jacobian, rng, num_samples):
        *batch, _, n = jacobian.shape
        return self.std * rng.standard_normal((*batch, num_samples, n))

    def covariance(self, jacobian):
        *batch, _, n = jacobian.shape
        return np.broadcast_to(self.std**2 * np.eye(n), (*batch, n, n))

    def distribution(self, mean, jacobian=None):
        """``N(μ, σ² I)`` with independent joints: SB3's ``DiagGaussianDistribution`` (PPO's policy)."""
        return diagonal_gaussian(mean, self.std)

    @classmethod
    def for_mean_squared_norm(cls, mean_squared_norm: float, n: int) -> JointSpaceNoise:
        """``σ = √(E‖u‖² / n)``."""
        return cls(float(np.sqrt(mean_squared_norm / n)))


@dataclass
class TaskSpaceNoise(ActionNoise):
    """Task-space noise through the Jacobian method of power p, plus null-space noise.

    :param power: p of the Jacobian method (:data:`~taskexp.exploration.limits.POWER`).
    :param task_std: σ_v, a number or an array of one value per batch entry (shape ``(...)``); for
        :meth:`distribution` only, also a tensor (it may require grad) broadcastable to ``(B, m)``: one
        value per task axis (a non-isotropic ``Σ_v``, as the TAAS policy learns it).
    :param null_std: σ₀ of the null-space noise; 0 (or ``None``) for none (100 % NSR); for
        :meth:`distribution` only, also a tensor.
    """

    limits: ClassVar[dict[str, Limit]] = {"power": POWER, "nsr": NSR}

    power: float
    task_std: float | np.ndarray | torch.Tensor
    null_std: float | torch.Tensor | None = 0.0

    def _task_std(self) -> np.ndarray:
        if not isinstance(self.task_std, (numbers.Real, np.ndarray)) or not isinstance(self.null_std, (
                numbers.Real, type(None))):
            raise TaskexpError("the NumPy sampler of TaskSpaceNoise takes numbers and arrays; tensors (learnable "
                               "standard deviations) are for distribution() only")
        return np.asarray(self.task_std, dtype=float)[..., None, None]

    def sample(self, jacobian, rng, num_samples):
        *batch, m, n = jacobian.shape
        method = JacobianMethod(jacobian, self.power)
        task = self._task_std() * rng.standard_normal((*batch, num_samples, m))
        actions = method.apply(task)
        if self.has_null_space_noise:
            # The projector is symmetric, so u₀ @ Pᵀ = u₀ @ P.
            null = rng.standard_normal((*batch, num_samples, n))
            actions = actions + self.null_std * null @ method.null_space_projector
        return actions

    def covariance(self, jacobian):
        method = JacobianMethod(jacobian, self.power)
        task_part = method.method_matrix @ method.method_matrix.swapaxes(-1, -2)
        if not self.has_null_space_noise:
            return self._task_std() ** 2 * task_part
        return self._task_std() ** 2 * task_part + float(cast(float, self.null_std)) ** 2 * method.null_space_projector

    @property
    def has_null_space_noise(self) -> bool:
        """Whether σ₀ is given and not 0 (below 100 % NSR)."""
        if self.null_std is None:
            return False
        return not isinstance(self.null_std, numbers.Real) or self.null_std > 0

    def distribution(self, mean, jacobian=None):
        """The TAAS distribution :class:`~taskexp.taas.distribution.TaskSpaceGaussian` (§4.5) at ``J``;
        without null-space noise the density on the task subspace (as the thesis prescribes)."""
        if jacobian is None:
            raise TaskexpError("the task-space noise model needs the Jacobian for its distribution")
        import torch

        from taskexp.taas.distribution import TaskSpaceGaussian

        null_std = self.null_std if self.has_null_space_noise else None
        # a NumPy σ_v is one value per batch entry (this class's convention), a tensor one per task axis or
        # broadcastable to (B, m) (TaskSpaceGaussian's)
        task_std = torch.as_tensor(self.task_std)[..., None] if isinstance(self.task_std, np.ndarray) else self.task_std
        return TaskSpaceGaussian(mean, jacobian, task_std, null_std, self.power)

    @classmethod
    def for_mean_squared_norm(cls, jacobian: np.ndarray, power: float, mean_squared_norm: float,
                              scaling: str = "per-config", reference: np.ndarray | None = None
                              ) -> TaskSpaceNoise:
        """Pure Jacobian method of power p with σ_v from :func:`task_std_for_norm`.

        :param jacobian: the Jacobians the noise is drawn at, ``(..., m, n)``.
        :param scaling: ``per-config`` (``E‖u‖²`` exact at every Jacobian) or ``mean`` (one σ_v,
            ``E‖u‖²`` exact on average over ``reference``).
        :param reference: Jacobians that fix σ_v under ``mean`` scaling (default: ``jacobian``).
        """
        scale_from = reference if scaling == "mean" and reference is not None else jacobian
        return cls(power, task_std_for_norm(scale_from, power, mean_squared_norm, scaling), 0.0)

    @classmethod
    def null_space_reduction(cls, n: int, m: int, std_old: float, nsr_percent: float,
                             power: float = 0.0) -> TaskSpaceNoise:
        """TAAS noise with NSR: σ₀ = (1 − NSR)·σ_old and σ_v from eq. 4.5."""
        task_std, null_std = nsr_standard_deviations(n, m, std_old, nsr_percent)
        return cls(power, task_std, null_std)


def task_std_for_norm(jacobian: np.ndarray, power: float, mean_squared_norm: float,
                      scaling: str) -> float | np.ndarray:
    """Task-space standard deviation σ_v of the Jacobian method of power p for a requested ``E‖u‖²``.

    ``u = J_p† v`` with ``v ~ N(0, σ_v² I_m)`` has ``E‖u‖² = σ_v² Σ s_i^{2p}`` (§4.1, Definition 1).

    * ``per-config``: ``σ_v²(c) = E‖u‖² / Σ s_i^{2p}(c)``, one σ_v per Jacobian, so every
      configuration gets exactly the requested mean squared norm;
    * ``mean``: ``σ_v² = E‖u‖² / mean_c Σ s_i^{2p}(c)``, one σ_v for all the Jacobians given, so
      the requested norm holds on average over them (thesis §4.6.1: each method is run "with
      varying standard deviations" and compared at its realised RMS action norm; see
      ``docs/entropy.md``). For p = 0, ``Σ s_i^0 = m`` and both readings coincide.

    :param jacobian: ``(..., m, n)``.
    :return: an array of shape ``(...)`` (``per-config``) or a float (``mean``).
    """
    trace = JacobianMethod(jacobian, power).method_trace
    if scaling == "per-config":
        return np.sqrt(mean_squared_norm / trace)
    if scaling == "mean":
        return float(np.sqrt(mean_squared_norm / np.mean(trace)))
    raise TaskexpError(f"norm scaling must be one of {', '.join(NORM_SCALINGS)}, got {scaling!r}")


def nsr_standard_deviations(n: int, m: int, std_old: float, nsr_percent: float) -> tuple[float, float]:
    """Task- and null-space standard deviations for a Null Space Reduction (eq. 4.5).

    ``σ₀ = (1 − NSR/100)·σ_old`` and ``σ_v = √(n/m·σ_old² − (n−m)/m·σ₀²)``, which keeps the
    mean squared action norm of p = 0 sampling at ``n·σ_old²``.

    :return: ``(σ_v, σ₀)``.
    """
    NSR.check(nsr_percent)
    if std_old <= 0:
        raise TaskexpError(f"standard deviation must be positive, got {std_old}")
    if m > n:
        raise TaskexpError(f"null space reduction needs m <= n (got m={m}, n={n})")
    null_std = (1.0 - nsr_percent / 100.0) * std_old
    task_std = np.sqrt(n / m * std_old**2 - (n - m) / m * null_std**2)
    return float(task_std), float(null_std)


def diagonal_gaussian(mean: torch.Tensor, std: Any) -> Distribution:
    """``N(μ, diag σ²)`` over the last axis: the distribution of SB3's ``DiagGaussianDistribution``
    (``Normal(μ, σ)``, log-probabilities and entropies summed over the action dimensions).

    :param mean: ``μ``, shape ``(B, n)``.
    :param std: σ, a number or a tensor broadcastable to ``mean`` (may require grad).
    """
    import torch
    from torch.distributions import Independent, Normal

    scale = torch.as_tensor(std, dtype=mean.dtype, device=mean.device).expand_as(mean)
    return Independent(Normal(mean, scale), 1)
