"""Planar N-link arm with analytic kinematics (thesis Fig. 4.4a, Table A.7)."""

from __future__ import annotations

import numpy as np

from taskexp.kinematics.arrays import array_namespace, is_torch
from taskexp.robots.base import Limits, Robot


class PlanarArm(Robot):
    """Planar serial arm of revolute joints acting in the x-y plane.

    Joint ``i`` rotates link ``i`` relative to link ``i-1``; with cumulative angles
    ``φ_k = Σ_{i≤k} q_i``, the end-effector is ``x = Σ_k l_k (cos φ_k, sin φ_k)`` and
    ``∂x/∂q_i = Σ_{k≥i} l_k (−sin φ_k, cos φ_k)``. ``fk`` and ``jacobian`` accept NumPy arrays or
    torch tensors (the batched trainer's Jacobians: torch's vectorised cos/sin are much faster).

    :param link_lengths: length of each link (thesis: four links of length 1).
    :param action_limit: symmetric joint-velocity limit in rad/s (thesis: π).
    :param control_dt: control period in s (thesis: 10 Hz → 0.1).
    """

    def __init__(self, link_lengths=(1.0, 1.0, 1.0, 1.0), action_limit: float = np.pi,
                 control_dt: float = 0.1, name: str = "planar4"):
        self.link_lengths = np.asarray(link_lengths, dtype=float)
        n = len(self.link_lengths)
        super().__init__(name, Limits(np.full(n, -np.inf), np.full(n, np.inf)),
                         np.full(n, action_limit), control_dt)

    @property
    def n(self) -> int:
        return len(self.link_lengths)

    @property
    def m(self) -> int:
        return 2

    def _link_vectors(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xp = array_namespace(q)
        lengths = xp.as_tensor(self.link_lengths, dtype=q.dtype) if is_torch(q) else self.link_lengths
        phi = xp.cumsum(q if is_torch(q) else np.asarray(q, dtype=float), axis=-1)
        return lengths * xp.cos(phi), lengths * xp.sin(phi)

    def fk(self, q: np.ndarray) -> np.ndarray:
        dx, dy = self._link_vectors(q)
        return array_namespace(q).stack([dx.sum(-1), dy.sum(-1)], axis=-1)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        xp = array_namespace(q)
        dx, dy = self._link_vectors(q)
        # Suffix sums Σ_{k≥i}: joint i moves every link k >= i.
        links = xp.stack([-dy, dx], axis=-2)  # (..., 2, n)
        return links.sum(-1, keepdims=True) - xp.cumsum(links, axis=-1) + links

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """Base, joint and end-effector positions for drawing: shape ``(..., n + 1, 2)``."""
        dx, dy = self._link_vectors(q)
        points = np.cumsum(np.stack([dx, dy], axis=-1), axis=-2)
        return np.concatenate([np.zeros_like(points[..., :1, :]), points], axis=-2)

    def workspace_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        reach = self.link_lengths.sum()
        return np.full(2, -reach), np.full(2, reach)

    @property
    def reach(self) -> float:
        return float(self.link_lengths.sum())
