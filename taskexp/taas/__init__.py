"""Task-Space-Aware Action Sampling (TAAS, thesis §4.5): distribution and SB3 policies.

The policies import stable-baselines3; they are loaded on first attribute access so that
``import taskexp.taas`` (and the distribution) stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from taskexp.taas.distribution import TaskSpaceGaussian

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.taas.policy import TAASPolicy, UniformInitPolicy, joint_angles

_POLICY_NAMES = ("TAASPolicy", "UniformInitPolicy", "joint_angles")


def __getattr__(name: str) -> Any:
    if name in _POLICY_NAMES:
        from taskexp.taas import policy

        return getattr(policy, name)
    raise AttributeError(f"module 'taskexp.taas' has no attribute {name!r}")


__all__ = ["TAASPolicy", "TaskSpaceGaussian", "UniformInitPolicy", "joint_angles"]
