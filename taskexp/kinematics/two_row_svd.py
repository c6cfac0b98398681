"""Closed-form eSVD of 2 × n Jacobians (planar task space), batched over leading axes.

:func:`taskexp.kinematics.jacobian_methods.esvd` calls LAPACK once per matrix, which costs a
few microseconds each: for the batched trainer's minibatches (thousands of 2 × 4 planar
Jacobians, a hundred times per update) that dominates everything else. For ``m = 2`` the
eSVD has a closed form made of element-wise operations:

* ``J Jᵀ = [[p, r], [r, q]]`` with ``p = ‖a‖², q = ‖b‖², r = a·b`` for the rows ``a, b``;
  its eigenvalues are ``s₁² = (p + q)/2 + √(((p − q)/2)² + r²)`` and
  ``s₂² = det(J Jᵀ) / s₁²``, with ``det(J Jᵀ) = Σ_{i<j} (a_i b_j − a_j b_i)²``
  (Cauchy–Binet, free of the cancellation in ``pq − r²``);
* ``U`` is the rotation by ``θ = ½ atan2(2r, p − q)``;
* the right singular vectors are ``v_i = Jᵀ u_i / s_i`` (``v₂`` re-orthogonalised against
  ``v₁``; where ``s₂`` vanishes any unit vector orthogonal to ``v₁`` is one);
* the null-space basis ``V R`` (the last ``n − 2`` columns of ``V``) completes ``v₁, v₂`` to an
  orthonormal basis with two Householder reflections (those of a QR factorisation of
  ``[v₁ v₂]``).

The result satisfies the contract of ``esvd`` (``J = U S Pᵀ Vᵀ``, ``U`` and ``V`` orthogonal,
singular values descending and floored), so every quantity of §4.5 built from it (the
method matrix, densities, entropies) is the same as with LAPACK. Singular vectors are
unique only up to sign, and the null-space basis only up to a rotation: samples drawn in
the null space from the same standard-normal draws differ, their distribution does not.
"""

from __future__ import annotations

import torch

from taskexp.kinematics.jacobian_methods import DEFAULT_SINGULAR_FLOOR, esvd


# Vectors are stored batch-last, ``(n, B)``: every operation then runs over one contiguous batch
# axis (with the batch first, element-wise operations over rows of 2 or 4 numbers are several
# times slower in torch on the CPU).


def _norm(vector: torch.Tensor) -> torch.Tensor:
    """Euclidean norms of the columns of ``vector`` ``(n, B)`` (``linalg.vector_norm`` over a leading axis is slow)."""
    return (vector * vector).sum(0).sqrt()


def _normalised(vector: torch.Tensor, first: torch.Tensor | None = None) -> torch.Tensor:
    """``vector`` ``(n, B)`` made orthogonal to the unit vector ``first`` (if given) and normalised.

    Where nothing of it is left (a rank-deficient ``J``: the singular vector is not unique),
    the standard basis vector least aligned with ``first`` (``e₁`` without ``first``) is used instead.
    """
    residual = vector if first is None else vector - (vector * first).sum(0) * first
    norm = _norm(residual)
    degenerate = norm <= 1e-12 * _norm(vector).clamp(min=1.0)
    if bool(degenerate.any()):
        if first is None:
            fallback = torch.zeros_like(vector)
            fallback[0] = 1.0
        else:
            fallback = torch.nn.functional.one_hot(first.abs().argmin(0), first.shape[0]).to(first.dtype).T
            fallback = fallback - (fallback * first).sum(0) * first
        residual = torch.where(degenerate, fallback, residual)
        norm = _norm(residual)
    return residual / norm


def _reflector(x: torch.Tensor, axis: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Householder vector ``w = x + sign(x_axis)·e_axis`` of a unit ``x`` ``(n, B)`` and ``β = 2/‖w‖²``:
    ``H = I − β w wᵀ`` maps ``x`` to ``∓e_axis`` (``|w_axis| ≥ 1`` keeps it stable)."""
    w = x.clone()
    w[axis] += torch.copysign(torch.ones_like(x[axis]), x[axis])
    return w, 2.0 / (w * w).sum(0)


def _householder_completion(v1: torch.Tensor, v2: torch.Tensor) -> torch.Tensor:
    """Orthonormal basis ``(n, n − 2, B)`` of the complement of the orthonormal ``v1, v2`` ``(n, B)``.

    With ``H₁ v₁ = ∓e₁`` and ``H₂ H₁ v₂ = ∓e₂`` (``H₂`` leaves ``e₁`` alone), ``Q = H₁ H₂`` is
    orthogonal with its first two columns ``±v₁, ±v₂``; its last ``n − 2`` columns are the basis:
    ``Q E = H₁ (E − β₂ w₂ w₂[2:]ᵀ)`` for ``E = [e₃ … e_n]``.
    """
    n = v1.shape[0]
    w1, beta1 = _reflector(v1, 0)
    y = v2 - beta1 * (w1 * v2).sum(0) * w1  # H₁ v₂: orthogonal to e₁ up to rounding
    y[0] = 0.0
    w2, beta2 = _reflector(y, 1)
    identity = torch.eye(n, dtype=v1.dtype, device=v1.device)[:, 2:, None]
    columns = identity - (beta2 * w2)[:, None, :] * w2[None, 2:, :]
    return columns - (beta1 * w1)[:, None, :] * (w1[:, None, :] * columns).sum(0, keepdim=True)


def two_row_esvd(jacobian: torch.Tensor, singular_floor: float = DEFAULT_SINGULAR_FLOOR,
                 dtype: torch.dtype | None = None):
    """``(U, s, V)`` of ``J`` as :func:`~taskexp.kinematics.jacobian_methods.esvd` returns them,
    in closed form for ``J`` of shape ``(..., 2, n)`` with ``n ≥ 2`` (torch); other shapes go to ``esvd``.

    :param jacobian: torch tensor ``(..., 2, n)`` (float64 recommended near singularities).
    :param singular_floor: lower bound applied to the singular values.
    :param dtype: dtype of the results (contiguous); default ``jacobian.dtype``. The arithmetic
        runs in ``jacobian.dtype``; a lower ``dtype`` saves the caller's casts.
    :return: ``U (..., 2, 2)``, floored singular values ``s (..., 2)`` in descending order, ``V (..., n, n)``.
    """
    m, n = jacobian.shape[-2], jacobian.shape[-1]
    if m != 2 or n < 2 or not isinstance(jacobian, torch.Tensor):
        return tuple(x if dtype is None else x.to(dtype) for x in esvd(jacobian, singular_floor))
    dtype = jacobian.dtype if dtype is None else dtype
    batch = jacobian.shape[:-2]
    rows = jacobian.reshape(-1, 2, n).permute(1, 2, 0).contiguous()  # (2, n, B)
    a, b = rows[0], rows[1]
    p, q, r = (a * a).sum(0), (b * b).sum(0), (a * b).sum(0)
    half_difference = 0.5 * (p - q)
    largest = 0.5 * (p + q) + torch.hypot(half_difference, r)
    # det(J Jᵀ) = ‖long‖² ‖short − proj_long(short)‖² with ‖long‖ ≥ ‖short‖ (rows): accurate to
    # eps·s₁ in s₂, like LAPACK, where p·q − r² would lose s₂ near singular configurations.
    first_longer = p >= q
    longer, shorter = torch.where(first_longer, a, b), torch.where(first_longer, b, a)
    longer_norm2 = torch.maximum(p, q).clamp(min=torch.finfo(jacobian.dtype).tiny)
    residual = shorter - (r / longer_norm2) * longer
    smallest = longer_norm2 * (residual * residual).sum(0) / largest.clamp(min=torch.finfo(jacobian.dtype).tiny)
    singular_values = torch.stack([largest, smallest]).sqrt().clamp(min=singular_floor)  # (2, B)
    theta = 0.5 * torch.atan2(r, half_difference)
    cos, sin = torch.cos(theta), torch.sin(theta)
    left = torch.stack([cos, -sin, sin, cos]).reshape(2, 2, -1)  # columns u₁, u₂ (batch last)
    v1 = _normalised(cos * a + sin * b)  # Jᵀu₁ / s₁
    v2 = _normalised(cos * b - sin * a, v1)  # Jᵀu₂ / s₂, made exactly orthogonal to v₁
    # The null-space basis only has to be orthonormal to v₁, v₂ in the precision of the results.
    v1, v2 = v1.to(dtype), v2.to(dtype)
    right = torch.empty(n, n, a.shape[-1], dtype=dtype, device=jacobian.device)  # V, batch last
    right[:, 0], right[:, 1], right[:, 2:] = v1, v2, _householder_completion(v1, v2)

    def batch_first(x: torch.Tensor, *shape: int) -> torch.Tensor:
        return x.to(dtype).movedim(-1, 0).contiguous().reshape(*batch, *shape)

    return batch_first(left, 2, 2), batch_first(singular_values, 2), batch_first(right, n, n)
