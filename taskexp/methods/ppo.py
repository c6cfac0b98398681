"""``ppo``: PPO with SB3's state-independent diagonal Gaussian in joint space (thesis §3.1.4).

The baseline of every table: the thesis' network and initialisation (Table A.8) around
SB3's stock policy, :class:`~taskexp.taas.policy.UniformInitPolicy`.
"""

from __future__ import annotations

from typing import Any

from taskexp.methods.base import Method


class PPOMethod(Method):
    """Plain PPO: ``u ~ N(μ_θ(s), diag(σ²))``, σ initialised to the run's Std."""

    name = "ppo"
    label = "PPO"
    help = "PPO with SB3's diagonal Gaussian in joint space (the baseline)"
    batched_head = "gaussian"

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        return self.gaussian_policy(config)
