"""Batch-last torch kernels for thousands of small Jacobians at once (the batched trainer's TAAS update).

In a PPO update of the batched trainer, every minibatch needs the Jacobian ``J(q + Δt μ)`` of
each of its samples and the eSVD of it (thesis §4.5; S agents × 500 samples: thousands of
3 × 7 TIAGo Jacobians, a hundred times per update). With the batch as the *first* axis, torch
spends its time on per-matrix work: 3 × 3 rotation products through ``bmm`` (~0.1 µs each),
and LAPACK's SVD once per matrix (several µs each). Stored *batch last*, ``(rows, cols, B)``,
every operation runs over one contiguous batch axis, so both become a few dozen element-wise
kernels over all matrices at once:

* :class:`ChainJacobian`: the positional Jacobian of a URDF chain
  (:class:`~taskexp.robots.urdf.KinematicChain`), the same product of transforms as
  :class:`~taskexp.robots.urdf.BatchedChainKinematics` (column ``i`` is ``z_i × (p_ee − p_i)``):
  each joint's turn ``O_i Rot(a_i, q_i) = K0_i + cos q_i K1_i + sin q_i K2_i`` (Rodrigues'
  formula with the joint offset folded in) is applied as one matrix product of the running
  rotation with the constant ``[K0 K1 K2 | O_i a_i | t_i]`` and two element-wise combinations.
* :func:`jacobi_esvd`: the eSVD ``(U, s, V)`` of :func:`~taskexp.kinematics.jacobian_methods.esvd`
  for ``m ≤ n``: the eigen-decomposition ``J Jᵀ = U diag(s²) Uᵀ`` by cyclic Jacobi rotations
  (``m × m``, converged to double precision), the scaled right singular vectors ``B = Jᵀ U``
  (``s_i = ‖b_i‖``, sorted descending), and ``V`` from a Householder QR of ``B``: its first ``m``
  columns are ``b_i / s_i`` (signs matched), its last ``n − m`` an orthonormal basis of the
  null space ``V R``. Where ``J`` loses rank the QR still yields an orthogonal ``V`` (any
  orthonormal completion is a valid eSVD there).

Both return batch-first tensors (views of the batch-last results where possible), so they
plug into :class:`~taskexp.taas.distribution.TaskSpaceGaussian` (``decomposition=``) unchanged.
Singular vectors are unique only up to sign and the null-space basis only up to a rotation,
so null-space samples from the same standard-normal draws differ from LAPACK's; densities,
entropies and the distribution do not (tested against LAPACK).
"""

from __future__ import annotations

import numpy as np
import torch

from taskexp.kinematics.jacobian_methods import DEFAULT_SINGULAR_FLOOR, esvd

#: Most Jacobi sweeps; 3 × 3 problems converge to double precision in 3–5.
MAX_SWEEPS = 12


def sum_rows(x: torch.Tensor, dim: int = 0, keepdim: bool = False) -> torch.Tensor:
    """``x.sum(dim)`` added one slice after the other: each matrix's bits do not depend on the batch around it
    (torch's reduction kernels associate a sum differently at a SIMD vector's lanes than at its tail, so by a
    matrix's place in the batch; the batched trainer's groups need the same bits for any batch, docs/batched.md).

    :param x: the tensor, batch last.
    :param dim: the axis summed over (a short one: rows or columns of small matrices).
    :param keepdim: keep ``dim`` with size 1.
    """
    parts = x.unbind(dim)
    total = parts[0]
    for part in parts[1:]:
        total = total + part
    return total.unsqueeze(dim) if keepdim else total


class ChainJacobian:
    """Positional Jacobians of a URDF chain on float64 torch tensors, computed batch last.

    :param chain: the robot's :class:`~taskexp.robots.urdf.KinematicChain` (``UrdfRobot.chain``).
    """

    def __init__(self, chain):
        offsets, axes = np.asarray(chain.offsets, dtype=float), np.asarray(chain.axes, dtype=float)
        self.n = len(axes)
        rotations, translations = offsets[:, :3, :3], offsets[:, :3, 3]
        skew = np.zeros((self.n, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        skew -= skew.transpose(0, 2, 1)
        outer = axes[:, :, None] * axes[:, None, :]
        # Per joint, the 11 columns [K0 K1 K2 | O a | t] a running rotation is multiplied with.
        constants = np.concatenate([rotations @ outer, rotations @ (np.eye(3) - outer), rotations @ skew,
                                    rotations @ axes[:, :, None], translations[:, :, None]], -1)
        #: ``(n, 11, 3)``: transposed, so that ``constants[i] @ R`` maps a batch-last ``R (3, 3, B)``.
        self.constants = torch.as_tensor(constants.transpose(0, 2, 1).copy())
        self.ee_translation = torch.as_tensor(np.asarray(chain.ee_offset, dtype=float)[:3, 3])

    def batch_last(self, q: torch.Tensor) -> torch.Tensor:
        """Jacobians ``(3, n, B)`` of configurations ``q (n, B)`` (float64)."""
        cos, sin = torch.cos(q), torch.sin(q)
        axes, steps = [], []
        rotation = None  # R_{i-1}, (3, 3, B); the identity before the first joint
        for i in range(self.n):
            if rotation is None:
                product = self.constants[i].T[:, :, None].expand(3, 11, q.shape[1])
            else:
                product = torch.matmul(self.constants[i], rotation)  # (3, 11, B): R_{i-1} [K0 K1 K2 | O a | t]
            axes.append(product[:, 9])  # z_i = R_{i-1} O_i a_i
            steps.append(product[:, 10])  # R_{i-1} t_i
            rotation = product[:, 0:3] + cos[i] * product[:, 3:6] + sin[i] * product[:, 6:9]
        origins = torch.cumsum(torch.stack(steps), 0)  # p_i = Σ_{k ≤ i} R_{k-1} t_k, (n, 3, B)
        assert rotation is not None  # a chain has at least one joint
        ee = origins[-1] + sum_rows(rotation * self.ee_translation[None, :, None], 1)
        z, d = torch.stack(axes), ee - origins  # (n, 3, B)
        return torch.stack([z[:, 1] * d[:, 2] - z[:, 2] * d[:, 1], z[:, 2] * d[:, 0] - z[:, 0] * d[:, 2],
                            z[:, 0] * d[:, 1] - z[:, 1] * d[:, 0]])  # columns z_i × (p_ee − p_i)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """Jacobians ``(..., 3, n)`` of configurations ``q (..., n)`` (float64; a batch-first view)."""
        batch = q.shape[:-1]
        jacobian = self.batch_last(q.reshape(-1, self.n).T.contiguous())
        return jacobian.permute(2, 0, 1).reshape(*batch, 3, self.n)


def _symmetric_jacobi(gram: dict[tuple[int, int], torch.Tensor], m: int) -> list[torch.Tensor]:
    """Eigenvectors of symmetric ``m × m`` matrices by cyclic Jacobi rotations (Golub & Van Loan §8.5).

    Rotation ``(p, q)`` zeroes ``a_pq`` with the angle ``φ = ½ atan(2 a_pq / (a_qq − a_pp))``
    (``|φ| ≤ π/4``, the stable choice); sweeps repeat until the off-diagonal part is below
    double precision relative to the diagonal (3 × 3: four sweeps from the start, checked from the third).
    Each matrix stops at its own convergence (later sweeps leave it as it is), so its result does not
    depend on the other matrices of the batch.

    :param gram: the upper triangle, ``(a, b) → (B,)`` for ``a ≤ b``; diagonalised in place
        (the eigenvalues end on its diagonal).
    :return: the eigenvectors, ``m`` tensors ``(m, B)`` (columns of ``U``).
    """
    batch, dtype = gram[0, 0].shape[0], gram[0, 0].dtype
    columns = [torch.zeros(m, batch, dtype=dtype) for _ in range(m)]
    for j in range(m):
        columns[j][j] = 1.0
    zero = torch.zeros(batch, dtype=dtype)
    eps2 = torch.finfo(dtype).eps ** 2
    converged = torch.zeros(batch, dtype=torch.bool)

    def keep(old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:  # a converged matrix stays as it is
        return torch.where(converged, old, new)

    for sweep in range(MAX_SWEEPS):
        for p in range(m):
            for q in range(p + 1, m):
                a_pq = gram[p, q]
                angle = 0.5 * torch.nan_to_num(torch.atan(2 * a_pq / (gram[q, q] - gram[p, p])), nan=0.0)
                c, s = torch.cos(angle), torch.sin(angle)
                shift = s / c * a_pq  # t·a_pq with t = tan φ
                gram[p, p], gram[q, q], gram[p, q] = keep(gram[p, p], gram[p, p] - shift), \
                    keep(gram[q, q], gram[q, q] + shift), keep(a_pq, zero)
                for r in range(m):
                    if r not in (p, q):
                        rp, rq = (min(r, p), max(r, p)), (min(r, q), max(r, q))
                        gram[rp], gram[rq] = keep(gram[rp], torch.addcmul(c * gram[rp], s, gram[rq], value=-1)), \
                            keep(gram[rq], torch.addcmul(c * gram[rq], s, gram[rp]))
                columns[p], columns[q] = keep(columns[p], torch.addcmul(c * columns[p], s, columns[q], value=-1)), \
                    keep(columns[q], torch.addcmul(c * columns[q], s, columns[p]))
        if sweep >= 2:
            off = sum_rows(torch.stack([zero, *(gram[a, b] ** 2 for a in range(m) for b in range(a + 1, m))]))
            converged = converged | (off <= eps2 * sum_rows(torch.stack([gram[a, a] ** 2 for a in range(m)])))
            if bool(converged.all()):
                break
    return columns


def _householder_basis(columns: torch.Tensor) -> torch.Tensor:
    """``Q (n, n, B)`` of a Householder QR of ``columns (n, m, B)`` whose columns are mutually
    orthogonal: ``Q[:, j]`` points along column ``j`` (sign matched) for nonzero columns, and
    ``Q[:, m:]`` spans their orthogonal complement. ``columns`` is overwritten."""
    n, m, batch = columns.shape
    vectors, betas, signs = [], [], []
    one = torch.ones(batch, dtype=columns.dtype)
    for j in range(m):
        x = columns[j:, j]
        norm = sum_rows(x * x).sqrt()
        w = x.clone()
        w[0] += torch.copysign(norm, x[0])  # H = I − β w wᵀ maps x to −sign(x₀)‖x‖ e₁
        beta = torch.nan_to_num(2 / sum_rows(w * w), posinf=0.0)  # x = 0: H = I
        if j + 1 < m:
            rest = columns[j:, j + 1:]
            columns[j:, j + 1:] = rest - (beta * w)[:, None] * sum_rows(w[:, None] * rest, keepdim=True)
        vectors.append(w)
        betas.append(beta)
        signs.append(torch.where(beta > 0, -torch.copysign(one, x[0]), one))  # sign of R_jj
    basis = torch.zeros(n, n, batch, dtype=columns.dtype)
    basis[range(n), range(n)] = 1.0
    for j in reversed(range(m)):  # Q = H_0 H_1 ⋯ H_{m-1}, accumulated backwards on the active block
        block, w = basis[j:, j:], vectors[j]
        basis[j:, j:] = block - (betas[j] * w)[:, None] * sum_rows(w[:, None] * block, keepdim=True)
    basis[:, :m] *= torch.stack(signs)[None]
    return basis


def jacobi_esvd(jacobian: torch.Tensor, singular_floor: float = DEFAULT_SINGULAR_FLOOR,
                dtype: torch.dtype | None = None):
    """``(U, s, V)`` of ``J`` as :func:`~taskexp.kinematics.jacobian_methods.esvd` returns them, for
    ``J (..., m, n)`` with ``m ≤ n`` (torch; other shapes go to ``esvd``), batch last inside.

    :param jacobian: torch tensor ``(..., m, n)``; float64 recommended (the eigen-decomposition of
        ``J Jᵀ`` squares the condition number).
    :param singular_floor: lower bound applied to the singular values.
    :param dtype: dtype of the results; default ``jacobian.dtype``. ``U`` and ``s`` are computed
        in ``jacobian.dtype``, ``V`` (the Householder QR) in ``dtype``: a lower ``dtype`` halves the
        largest part of the work where the caller needs no more (the TAAS distribution casts to
        the policy's float32).
    :return: ``U (..., m, m)``, floored singular values ``s (..., m)`` in descending order, ``V (..., n, n)``.
    """
    m, n = jacobian.shape[-2], jacobian.shape[-1]
    if m > n or not isinstance(jacobian, torch.Tensor):
        return tuple(x if dtype is None else x.to(dtype) for x in esvd(jacobian, singular_floor))
    dtype = jacobian.dtype if dtype is None else dtype
    batch = jacobian.shape[:-2]
    rows = jacobian.reshape(-1, m, n).permute(1, 2, 0).contiguous()  # (m, n, B); free for ChainJacobian's output
    gram = {(a, b): sum_rows(rows[a] * rows[b]) for a in range(m) for b in range(a, m)}  # J Jᵀ
    left = _symmetric_jacobi(gram, m)
    scaled = [sum_rows(rows * u[:, None, :]) for u in left]  # b_j = Jᵀ u_j = s_j v_j, (n, B)
    singular_values = [sum_rows(b * b).sqrt() for b in scaled]
    for a in range(m):  # selection sort by descending s (a sorting network for m ≤ 3)
        for b in range(a + 1, m):
            swap = singular_values[a] < singular_values[b]
            for items in (singular_values, left, scaled):
                items[a], items[b] = torch.where(swap, items[b], items[a]), torch.where(swap, items[a], items[b])
    right = _householder_basis(torch.stack(scaled, 1).to(dtype))

    def batch_first(x: torch.Tensor, *shape: int) -> torch.Tensor:
        return x.movedim(-1, 0).contiguous().reshape(*batch, *shape)

    return (batch_first(torch.stack(left, 1).to(dtype), m, m),
            batch_first(torch.stack(singular_values).clamp(min=singular_floor).to(dtype), m),
            batch_first(right, n, n))
