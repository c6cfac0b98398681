"""PPO hyperparameters of a learning run (thesis Tables A.8, A.10 and A.12).

A value type at the bottom of taskexp's layers (next to :mod:`taskexp.errors`), free of heavy imports:
every :class:`~taskexp.envs.EnvSpec` carries its defaults, methods adapt them
(:meth:`~taskexp.methods.base.Method.hyperparameters`) and a :class:`~taskexp.agents.config.RunConfig` stores them.
Where the thesis is silent, the value is marked *ours*; every value is stored with the run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import ClassVar

from taskexp.errors import ConfigError


@dataclass(frozen=True)
class PPOHyperparameters:
    """PPO settings (thesis Tables A.8, A.10, A.12).

    :param learning_rate: Adam step size (thesis: 3e-4).
    :param clip_range: PPO clipping ratio (thesis: 0.2; TSB clips each of its two ratios at 0.1).
    :param ent_coef: entropy coefficient (thesis: 0 for reaching, 0.004 for the shelf).
    :param gae_lambda: GAE λ (thesis: 0.98).
    :param n_epochs: policy update epochs per rollout (thesis: 10).
    :param episodes_per_update: full episodes per rollout (thesis: 10; shelf 20). They run as
        that many environment copies in lock-step for one horizon.
    :param policy_hidden: hidden units of the policy network (thesis: 64; shelf 256).
    :param value_hidden: hidden units of the value network (thesis: 64).
    :param hidden_layers: *ours*: the thesis says "64 hidden neurons"; we read one hidden layer.
    :param batch_size: *ours*: minibatch size; 300 gives 10 minibatches per epoch for planar
        rollouts of 3,000 steps.
    :param init_uniform: policy weights uniform in ±init_uniform, last-layer bias 0 (thesis A.8).
    :param max_grad_norm: *ours*: SB3's default 0.5.
    """

    learning_rate: float = 3e-4
    clip_range: float = 0.2
    ent_coef: float = 0.0
    gae_lambda: float = 0.98
    n_epochs: int = 10
    episodes_per_update: int = 10
    policy_hidden: int = 64
    value_hidden: int = 64
    hidden_layers: int = 1
    batch_size: int = 300
    init_uniform: float = 0.1
    max_grad_norm: float = 0.5

    #: The fields every stored configuration holds (as :data:`taskexp.agents.config.KEYED_FIELDS`): a
    #: hyperparameter added later defaults to ``None`` (SB3's behaviour) and is stored only where set.
    KEYED: ClassVar[tuple[str, ...]] = ("learning_rate", "clip_range", "ent_coef", "gae_lambda", "n_epochs",
                                        "episodes_per_update", "policy_hidden", "value_hidden", "hidden_layers",
                                        "batch_size", "init_uniform", "max_grad_norm")

    def to_config(self) -> dict:
        """The hyperparameters as stored in a run's configuration (see :attr:`KEYED`)."""
        return {name: value for name, value in asdict(self).items() if name in self.KEYED or value is not None}

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if value is None and field.name not in self.KEYED:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(field.name, f"must be a finite number, got {value!r}")
            if field.type == "int" and value != int(value):
                raise ConfigError(field.name, f"must be a whole number, got {value!r}")
        positive = ("learning_rate", "clip_range", "n_epochs", "episodes_per_update", "policy_hidden", "value_hidden",
                    "hidden_layers", "batch_size", "init_uniform", "max_grad_norm")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(name, f"must be positive, got {getattr(self, name)!r}")
        if self.ent_coef < 0:
            raise ConfigError("ent_coef", f"must be non-negative, got {self.ent_coef!r}")
        if not 0 <= self.gae_lambda <= 1:
            raise ConfigError("gae_lambda", f"must lie in [0, 1], got {self.gae_lambda!r}")
        if self.clip_range >= 1:
            raise ConfigError("clip_range", f"must lie in (0, 1), got {self.clip_range!r}")
