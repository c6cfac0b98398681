"""Jacobian methods of power p (thesis Definition 1, built on the eSVD of eq. 3.8).

For a Jacobian ``J ∈ R^{m×n}`` with eSVD ``J = U S Pᵀ Vᵀ`` (``m < n``) or ``J = U P S Vᵀ``
(``m > n``), ``S`` holds the ``k = min(m, n)`` singular values. Definition 1 gives

* the Jacobian method of power p:  ``u = V P S^p Uᵀ v = J_p† v``  (``n × m``),
* the pseudo-Jacobian of power p: ``J_p = U S^{-p} Pᵀ Vᵀ``          (``m × n``),

so ``p = -1`` is the pseudo-inverse method (``J_{-1} = J``) and ``p = +1`` the transpose
method (``J_1† = Jᵀ``). The pseudo-determinant is ``det J_p = Π s_i^{-p}`` (§3.4.2), the
null space of ``J_p`` is spanned by the last ``n - k`` columns of ``V`` (``V R`` in §4.5).

Near-singular Jacobians: singular values are floored at ``singular_floor`` (absolute,
default 1e-6) before any power is taken, so ``S^p`` and ``log det`` stay finite for every
real p. A floored direction still counts as task space (the null-space dimension is always
``n - k``), which keeps the densities of §4.5 well defined; it just gets a large or tiny
scale. The floor is a documented regularisation, not a rank decision.

Every function accepts NumPy arrays or torch tensors (batched over leading axes) and
returns the same kind; torch is never imported here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from taskexp.kinematics.arrays import array_namespace

DEFAULT_SINGULAR_FLOOR = 1e-6


def esvd(jacobian, singular_floor: float = DEFAULT_SINGULAR_FLOOR):
    """Extended SVD pieces of a batch of matrices.

    :param jacobian: array of shape ``(..., m, n)``.
    :param singular_floor: lower bound applied to the singular values.
    :return: ``(U, s, V)`` with ``U`` of shape ``(..., m, m)``, the floored singular values
        ``s`` of shape ``(..., k)`` in descending order, ``V`` of shape ``(..., n, n)``.
    """
    xp = array_namespace(jacobian)
    u, s, vh = xp.linalg.svd(jacobian, full_matrices=True)
    return u, s.clip(min=singular_floor), vh.mT


@dataclass
class JacobianMethod:
    """The Jacobian method of power p at a batch of Jacobians (Definition 1).

    :param jacobian: ``J`` of shape ``(..., m, n)`` (NumPy or torch).
    :param power: the power p (any real number).
    :param singular_floor: see the module docstring.
    """

    jacobian: Any
    power: float = 0.0
    singular_floor: float = DEFAULT_SINGULAR_FLOOR

    def __post_init__(self):
        self.U, self.singular_values, self.V = esvd(self.jacobian, self.singular_floor)
        self.m, self.n = self.jacobian.shape[-2], self.jacobian.shape[-1]
        self.k = min(self.m, self.n)
        self._Uk = self.U[..., :, : self.k]  # U P  (m > n) or U      (m <= n)
        self._Vk = self.V[..., :, : self.k]  # V    (m > n) or V P    (m <= n)

    def _scaled(self, exponent: float):
        return self.singular_values ** exponent

    @property
    def method_matrix(self):
        """``J_p† = V P S^p Uᵀ``, shape ``(..., n, m)``: maps task vectors to joint vectors."""
        return (self._Vk * self._scaled(self.power)[..., None, :]) @ self._Uk.mT

    @property
    def pseudo_jacobian(self):
        """``J_p = U S^{-p} Pᵀ Vᵀ``, shape ``(..., m, n)``."""
        return (self._Uk * self._scaled(-self.power)[..., None, :]) @ self._Vk.mT

    def apply(self, task_vectors):
        """``u = J_p† v`` for ``v`` of shape ``(..., m)`` or ``(..., S, m)`` (S samples per matrix)."""
        if task_vectors.ndim == self.jacobian.ndim - 1:
            return (self.method_matrix @ task_vectors[..., None])[..., 0]
        return task_vectors @ self.method_matrix.mT

    @property
    def log_pseudo_determinant(self):
        """``log det J_p = -p Σ log s_i`` (§3.4.2), shape ``(...)``."""
        xp = array_namespace(self.singular_values)
        return -self.power * xp.log(self.singular_values).sum(-1)

    @property
    def pseudo_determinant(self):
        """``det J_p = Π s_i^{-p}``; prefer :attr:`log_pseudo_determinant` numerically."""
        return array_namespace(self.singular_values).exp(self.log_pseudo_determinant)

    @property
    def null_space_basis(self):
        """Orthonormal basis ``V R`` of the null space of ``J_p``, shape ``(..., n, n - k)``."""
        return self.V[..., :, self.k:]

    @property
    def null_space_projector(self):
        """``I − J_p† J_p = V R Rᵀ Vᵀ``, shape ``(..., n, n)`` (§3.3.3)."""
        basis = self.null_space_basis
        return basis @ basis.mT

    @property
    def method_trace(self):
        """``Tr[J_p† J_p†ᵀ] = Σ s_i^{2p}``: the mean squared action norm per unit task variance."""
        return self._scaled(2 * self.power).sum(-1)
