"""The robot kinematics interface every robot implements.

A robot maps joint configurations ``q`` (shape ``(..., n)``) to end-effector positions
``x = f(q)`` (shape ``(..., m)``, thesis eq. 3.3) and gives the positional Jacobian
``J(q) = ∂f/∂q`` (shape ``(..., m, n)``, eq. 3.4). Everything is batched over leading axes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Limits:
    """Box limits ``lower <= value <= upper`` per joint (``inf`` where unbounded)."""

    lower: np.ndarray
    upper: np.ndarray
    _bounded: bool = field(init=False, repr=False, compare=False)  # (cached by __post_init__)

    @property
    def bounded(self) -> bool:
        """Whether any joint has a finite limit (continuous joints need no clipping)."""
        return self._bounded

    def __post_init__(self):
        object.__setattr__(self, "_bounded", bool(np.any(np.isfinite(self.lower)) or np.any(np.isfinite(self.upper))))

    def clip(self, values: np.ndarray) -> np.ndarray:
        return np.clip(values, self.lower, self.upper)


class Robot(ABC):
    """Kinematic model of a velocity-controlled serial robot.

    :param name: registry name.
    :param joint_limits: position limits in rad (``inf`` for continuous joints).
    :param action_limits: joint velocity limits in rad/s (symmetric: ``|u_i| <= limit_i``).
    :param control_dt: control period Δt in s; one step moves ``q ← q + Δt·u``.
    """

    def __init__(self, name: str, joint_limits: Limits, action_limits: np.ndarray, control_dt: float):
        self.name = name
        self.joint_limits = joint_limits
        self.action_limits = np.asarray(action_limits, dtype=float)
        self.control_dt = float(control_dt)

    @property
    @abstractmethod
    def n(self) -> int:
        """Joint (action) dimension."""

    @property
    @abstractmethod
    def m(self) -> int:
        """Task-space dimension (end-effector position)."""

    @abstractmethod
    def fk(self, q: np.ndarray) -> np.ndarray:
        """End-effector position ``f(q)``, shape ``(..., m)``."""

    @abstractmethod
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Positional Jacobian ``∂f/∂q``, shape ``(..., m, n)``."""

    def sample_configurations(self, rng: np.random.Generator, count: int, fraction: float = 1.0) -> np.ndarray:
        """Joint configurations uniform over the central ``fraction`` of each joint range.

        Continuous joints (infinite limits) are drawn uniformly from ``[-π, π)``.
        """
        lower = np.where(np.isfinite(self.joint_limits.lower), self.joint_limits.lower, -np.pi)
        upper = np.where(np.isfinite(self.joint_limits.upper), self.joint_limits.upper, np.pi)
        center, half = (upper + lower) / 2, fraction * (upper - lower) / 2
        return rng.uniform(center - half, center + half, size=(count, self.n))

    def step(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Kinematic step ``q + Δt·u`` with ``u`` clipped to the action limits and the
        result clipped to the joint limits."""
        u = np.minimum(np.maximum(u, -self.action_limits), self.action_limits)
        q_next = q + self.control_dt * u
        return self.joint_limits.clip(q_next) if self.joint_limits.bounded else q_next

    def workspace_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box enclosing the reachable workspace (used to bin positions).

        Default: the range of ``fk`` over 20,000 seeded random configurations, widened by 5 %.
        """
        x = self.fk(self.sample_configurations(np.random.default_rng(12345), 20_000))
        low, high = x.min(axis=0), x.max(axis=0)
        margin = 0.05 * (high - low)
        return low - margin, high + margin
