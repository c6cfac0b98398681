"""The TAAS action distribution: Gaussian noise split into task and null space (thesis §4.5).

Task-Space-Aware Action Sampling (Fig. 4.3) draws a task-space noise sample ``v``, maps it to
joint space with the Jacobian method of power p (Definition 1) and adds a null-space sample::

    u = μ_u + J_p† v + (I_n − J_p† J_p) u₀,     v ~ N(0, Σ_v),  u₀ ~ N(0, σ₀² I_n)

with ``Σ_v = diag(σ_v,1², …, σ_v,m²)`` (isotropic in the thesis, eq. 4.5; one learnable
standard deviation per task axis here). ``v`` lives in task (Cartesian) coordinates, so a
non-isotropic ``Σ_v`` is a density over the task-space sample itself, not over U-rotated
coordinates.

Action probability (§4.5). With ``v = J_p (u − μ_u)`` and ``û₀ = u − μ_u − J_p† v``::

    π(u|s) = N(v; 0, Σ_v) · N(Rᵀ Vᵀ û₀; 0, σ₀² I_{n−m}) · |det J_p|

where ``V R`` is an orthonormal basis of the null space of ``J_p`` and
``det J_p = Π s_i^{−p}`` the pseudo-determinant (§3.4.2). It is the density of the Gaussian
``N(μ_u, Σ_u)`` with ``Σ_u = J_p† Σ_v J_p†ᵀ + σ₀² (I − J_p†J_p)`` (§4.5), computed without
ever factorising the possibly badly conditioned ``Σ_u``.

Entropy (§4.5, splitting property of §3.2)::

    H(π(·|s)) = H(N(0, Σ_v)) + H(N(0, σ₀² I_{n−m})) − log |det J_p|

Without null-space noise (100 % NSR, ``null_std=None``) the action distribution is
degenerate; as the thesis prescribes, the null-space terms are dropped from both formulas.
``log_prob`` then is the density on the affine task subspace ``μ_u + range(J_p†)`` (with
respect to its own m-dimensional Lebesgue measure), evaluated at the projection of ``u``.

Non-redundant robots (``m ≥ n``) have no null space, so ``null_std`` is ignored. For
``m = n`` the formulas above are exact as they stand. For ``m > n`` the map ``v ↦ J_p† v``
is not injective and the task-space formula would not be a density over actions, so the
exact Gaussian ``N(μ_u, J_p† Σ_v J_p†ᵀ)`` (full rank) is used instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import ClassVar

import torch
from torch.distributions import Distribution, constraints

from taskexp.kinematics.jacobian_methods import DEFAULT_SINGULAR_FLOOR, esvd

SampleShape = torch.Size | list[int] | tuple[int, ...]  # as torch.distributions.Distribution.sample

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def _matvec(matrix: torch.Tensor, vector: torch.Tensor) -> torch.Tensor:
    """Batched ``matrix @ vector`` for ``matrix (..., a, b)`` and ``vector (..., b)`` (broadcasting)."""
    return (matrix @ vector.unsqueeze(-1)).squeeze(-1)


def gaussian_log_prob(residual: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """``log N(residual; 0, diag(std²))`` summed over the last axis (``std`` broadcasts)."""
    return (-0.5 * (residual / std) ** 2 - torch.log(std) - _HALF_LOG_2PI).sum(-1)


def gaussian_entropy(std: torch.Tensor) -> torch.Tensor:
    """``H(N(0, diag(std²))) = Σ (½ + ½ log 2π + log σ_i)`` over the last axis (eq. 3.2)."""
    return (0.5 + _HALF_LOG_2PI + torch.log(std)).sum(-1)


class TaskSpaceGaussian(Distribution):
    """Batched TAAS action distribution ``π(u|s)`` (thesis §4.5).

    :param mean: mean action ``μ_u``, shape ``(B, n)`` (any leading batch shape).
    :param jacobian: Jacobian ``J`` the method of power p is built on, shape ``(B, m, n)``;
        its SVD runs in its own dtype (pass float64 for accuracy near singularities), the
        resulting matrices are cast to ``mean.dtype``. Gradients flow through it only if it
        requires grad (the TAAS policy passes a constant, see :mod:`taskexp.taas.policy`).
    :param task_std: task-space standard deviations ``σ_v``, broadcastable to ``(B, m)``
        (a scalar, shape ``(m,)`` or per sample); may require grad.
    :param null_std: null-space standard deviation ``σ₀`` (positive, scalar or shape
        ``(B,)``), or ``None`` for no null-space noise (100 % NSR).
    :param power: power p of the Jacobian method.
    :param singular_floor: lower bound on the singular values (see :class:`JacobianMethod`).
    :param decomposition: how the eSVD ``(U, s, V)`` of ``J`` is computed: LAPACK through
        :func:`~taskexp.kinematics.jacobian_methods.esvd` by default; any function with its
        contract gives the same distribution (e.g. the closed form
        :func:`~taskexp.kinematics.two_row_svd.two_row_esvd` for 2-D task spaces).
    """

    arg_constraints: ClassVar[dict[str, constraints.Constraint]] = {}
    support = constraints.real_vector
    has_rsample = True

    def __init__(
        self,
        mean: torch.Tensor,
        jacobian: torch.Tensor,
        task_std: torch.Tensor | float,
        null_std: torch.Tensor | float | None = None,
        power: float = 0.0,
        singular_floor: float = DEFAULT_SINGULAR_FLOOR,
        decomposition: Callable = esvd,
    ):
        m, n = jacobian.shape[-2], jacobian.shape[-1]
        if mean.shape[-1] != n:
            raise ValueError(f"mean has {mean.shape[-1]} action dimensions but the Jacobian has n={n} columns")
        dtype, device = mean.dtype, mean.device
        self.loc = mean
        self.power = float(power)
        self.m, self.n = m, n
        # Everything is expressed in the eSVD frame J = U S Pᵀ Vᵀ: with w = Vᵀ(u − μ), the task
        # noise is v = U S^{-p} w[:k] and the null-space coordinates are w[k:] = Rᵀ Vᵀ(u − μ).
        # This needs one matrix-vector product per direction instead of building J_p† and J_p.
        left, singular_values, right = decomposition(jacobian.to(device), singular_floor)
        self.k = min(m, n)
        log_singular_values = torch.log(singular_values)
        #: ``U`` restricted to the ``k`` singular directions, shape ``(B, m, k)``.
        self.left = left[..., :, : self.k].to(dtype)
        #: ``V`` (right singular vectors, then the null-space basis ``V R``), shape ``(B, n, n)``.
        self.right = right.to(dtype)
        #: ``S^p`` (the method's scaling of each singular direction), shape ``(B, k)``.
        self.singular_scale = torch.exp(self.power * log_singular_values).to(dtype)
        #: ``log |det J_p| = −p Σ log s_i``, shape ``(B,)`` (§3.4.2).
        self.log_pseudo_determinant = (-self.power * log_singular_values.sum(-1)).to(dtype)
        self.task_std = torch.as_tensor(task_std, dtype=dtype, device=device)
        if self.task_std.ndim == 0:
            self.task_std = self.task_std.expand(m)
        self.null_std = None if null_std is None else torch.as_tensor(null_std, dtype=dtype, device=device)
        shapes = (mean.shape[:-1], jacobian.shape[:-2], self.task_std.shape[:-1])
        # torch.broadcast_shapes costs ~50 µs; the policy always passes matching batch shapes.
        batch_shape = shapes[0] if shapes[1] == shapes[0] and len(shapes[2]) == 0 else torch.broadcast_shapes(*shapes)
        self._scale_tril: torch.Tensor | None = None
        super().__init__(batch_shape, torch.Size((n,)), validate_args=False)

    # ----------------------------------------------------------------- structure
    @property
    def null_dim(self) -> int:
        """Null-space dimension ``n − k`` (``k = min(m, n)``); 0 for non-redundant robots."""
        return self.n - self.k

    @property
    def uses_null_space(self) -> bool:
        """Whether null-space noise is sampled and scored (``σ₀`` given and ``n > m``)."""
        return self.null_std is not None and self.null_dim > 0

    @property
    def overdetermined(self) -> bool:
        """``m > n``: the exact full-rank Gaussian is used (see the module docstring)."""
        return self.m > self.n

    def _null_std(self) -> torch.Tensor:
        """``σ₀`` with a trailing axis, broadcastable against ``(B, d)`` tensors."""
        assert self.null_std is not None
        return self.null_std.unsqueeze(-1)

    @property
    def method_matrix(self) -> torch.Tensor:
        """``J_p† = V P S^p Uᵀ``, shape ``(B, n, m)`` (Definition 1)."""
        return (self.right[..., :, : self.k] * self.singular_scale.unsqueeze(-2)) @ self.left.mT

    @property
    def null_space_basis(self) -> torch.Tensor:
        """``V R``, an orthonormal basis of the null space of ``J_p``, shape ``(B, n, n − k)``."""
        return self.right[..., :, self.k:]

    # ------------------------------------------------------------------- moments
    @property
    def mean(self) -> torch.Tensor:
        return self.loc.expand(self.batch_shape + self.event_shape)

    def mode(self) -> torch.Tensor:  # type: ignore[override]
        """The most likely action ``μ_u`` (a method, as in SB3's distributions)."""
        return self.mean

    @property
    def covariance_matrix(self) -> torch.Tensor:
        """``Σ_u = J_p† Σ_v J_p†ᵀ + σ₀² (I − J_p†J_p)`` (§4.5), shape ``(B, n, n)``.

        Singular at 100 % NSR for ``m < n``; only for inspection, never factorised for
        ``m ≤ n``.
        """
        task = (self.method_matrix * self.task_std.unsqueeze(-2) ** 2) @ self.method_matrix.mT
        if not self.uses_null_space:
            return task.expand(self.batch_shape + (self.n, self.n))
        basis = self.null_space_basis
        null = self._null_std().unsqueeze(-1) ** 2 * (basis @ basis.mT)
        return (task + null).expand(self.batch_shape + (self.n, self.n))

    @property
    def variance(self) -> torch.Tensor:
        return self.covariance_matrix.diagonal(dim1=-2, dim2=-1)

    def _overdetermined_scale_tril(self) -> torch.Tensor:
        """Cholesky factor of ``J_p† Σ_v J_p†ᵀ`` (full rank for ``m > n``)."""
        if self._scale_tril is None:
            self._scale_tril = torch.linalg.cholesky(self.covariance_matrix)
        return self._scale_tril

    # ------------------------------------------------------------------ sampling
    def rsample(self, sample_shape: SampleShape = torch.Size()) -> torch.Tensor:
        """Reparametrised TAAS sample ``u = μ + J_p† v + (I − J_p†J_p) u₀`` (Fig. 4.3).

        :return: shape ``sample_shape + (B, n)``.
        """
        shape = torch.Size(sample_shape) + self.batch_shape
        dtype, device = self.loc.dtype, self.loc.device
        task_noise = torch.randn((*shape, self.m), dtype=dtype, device=device)
        null_noise = (torch.randn((*shape, self.null_dim), dtype=dtype, device=device)
                      if self.uses_null_space else None)
        return self.transform(task_noise, null_noise)

    def transform(self, task_noise: torch.Tensor, null_noise: torch.Tensor | None = None) -> torch.Tensor:
        """The TAAS action ``u = μ + J_p† v + (I − J_p†J_p) u₀`` (Fig. 4.3) for standard-normal draws.

        :param task_noise: ``ε_v ~ N(0, I_m)``, shape ``(..., B, m)``; ``v = σ_v ε_v``.
        :param null_noise: ``ε₀ ~ N(0, I_{n−k})``, shape ``(..., B, n − k)``: the null-space
            coordinates ``Rᵀ Vᵀ u₀ = σ₀ ε₀``; ignored without null-space noise.
        :return: shape ``(..., B, n)``.
        """
        coordinates = self.singular_scale * _matvec(self.left.mT, self.task_std * task_noise)  # S^p Uᵀ v
        if self.uses_null_space:
            # (I − J_p†J_p) u₀ = V R (Rᵀ Vᵀ u₀), and Rᵀ Vᵀ u₀ ~ N(0, σ₀² I_{n−k}): drawn directly.
            assert null_noise is not None, "null-space noise needs null_noise"
            null_coordinates = self._null_std() * null_noise
            return self.loc + _matvec(self.right, torch.cat([coordinates, null_coordinates], -1))
        return self.loc + _matvec(self.right[..., :, : self.k], coordinates)

    def sample(self, sample_shape: SampleShape = torch.Size()) -> torch.Tensor:
        """A TAAS action sample (no gradient), shape ``sample_shape + (B, n)``."""
        with torch.no_grad():
            return self.rsample(sample_shape)

    def get_actions(self, deterministic: bool = False) -> torch.Tensor:
        """SB3's ``Distribution.get_actions``: the mean if ``deterministic`` else a sample."""
        return self.mode() if deterministic else self.sample()

    # ------------------------------------------------------------ density, entropy
    def _frame_coordinates(self, actions: torch.Tensor) -> torch.Tensor:
        """``w = Vᵀ (u − μ_u)``, shape ``(..., B, n)``."""
        return _matvec(self.right.mT, actions - self.loc)

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """``log π(u|s) = log N(v; 0, Σ_v) + log N(Rᵀ Vᵀ û₀; 0, σ₀² I) + log |det J_p|`` (§4.5).

        The null-space term is omitted without null-space noise (100 % NSR).

        :param actions: ``u`` of shape ``(..., B, n)``.
        :return: shape ``(..., B)``.
        """
        if self.overdetermined:
            residual = (actions - self.loc).unsqueeze(-1)
            scale_tril = self._overdetermined_scale_tril()
            whitened = torch.linalg.solve_triangular(scale_tril, residual, upper=False).squeeze(-1)
            half_log_det = torch.log(scale_tril.diagonal(dim1=-2, dim2=-1)).sum(-1)
            return -0.5 * (whitened**2).sum(-1) - half_log_det - self.n * _HALF_LOG_2PI
        frame = self._frame_coordinates(actions)  # one product serves both terms
        task_noise = _matvec(self.left, frame[..., : self.k] / self.singular_scale)
        log_prob = gaussian_log_prob(task_noise, self.task_std)
        if self.uses_null_space:
            log_prob = log_prob + gaussian_log_prob(frame[..., self.k:], self._null_std())
        return log_prob + self.log_pseudo_determinant

    def entropy(self) -> torch.Tensor:
        """``H = H(N(0, Σ_v)) + H(N(0, σ₀² I_{n−m})) − log |det J_p|`` (§4.5), shape ``(B,)``.

        The null-space term is omitted without null-space noise (100 % NSR).
        """
        if self.overdetermined:
            half_log_det = torch.log(self._overdetermined_scale_tril().diagonal(dim1=-2, dim2=-1)).sum(-1)
            return self.n * (0.5 + _HALF_LOG_2PI) + half_log_det
        entropy = gaussian_entropy(self.task_std) - self.log_pseudo_determinant
        if self.uses_null_space:
            entropy = entropy + self.null_dim * gaussian_entropy(self._null_std())  # σ₀ on each null axis
        return entropy.expand(self.batch_shape)

    def __repr__(self) -> str:
        null = "None" if self.null_std is None else tuple(self.null_std.shape)
        return (f"TaskSpaceGaussian(batch_shape={tuple(self.batch_shape)}, m={self.m}, n={self.n}, "
                f"power={self.power}, null_std={null})")
