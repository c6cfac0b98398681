"""PPO hyperparameters of a learning run, as the agents name them: :class:`PPOHyperparameters` is defined in
:mod:`taskexp.hyperparameters`, below the environments that carry its defaults (issue 18's layers).
"""

from __future__ import annotations

from taskexp.hyperparameters import PPOHyperparameters

__all__ = ["PPOHyperparameters"]
