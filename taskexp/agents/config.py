"""Configuration of one learning run: the task, the exploration method and PPO's hyperparameters.

Defaults follow the thesis' Tables A.8 (planar reaching), A.10 (TIAGo reaching) and A.12
(TIAGo shelf). Where the thesis is silent, our choices are marked *ours* below; every
value is stored with the run in the results database.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Literal

from taskexp.envs import get_env_spec
from taskexp.errors import TaskexpError

Method = Literal["ppo", "taas"]
EvalMode = Literal["stochastic", "deterministic"]


@dataclass(frozen=True)
class PPOHyperparameters:
    """PPO settings (thesis Tables A.8, A.10, A.12).

    :param learning_rate: Adam step size (thesis: 3e-4).
    :param clip_range: PPO clipping ratio (thesis: 0.2).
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


HYPERPARAMETERS = {
    "planar-reach": PPOHyperparameters(),                      # Table A.8
    "tiago-reach": PPOHyperparameters(batch_size=500),         # Table A.10 (batch: ours)
    "tiago-shelf": PPOHyperparameters(ent_coef=0.004, episodes_per_update=20, policy_hidden=256,
                                      batch_size=1000),        # Table A.12 (batch: ours)
}


@dataclass(frozen=True)
class RunConfig:
    """One training run.

    :param env: environment name.
    :param method: ``ppo`` (SB3's diagonal Gaussian) or ``taas`` (TAAS policy).
    :param std: initial standard deviation σ_old (the "Std" of the thesis' tables).
    :param nsr: Null Space Reduction in percent (TAAS only; ``ppo`` stores ``None``).
    :param power: Jacobian power p (TAAS only; thesis: 0).
    :param seed: seed of the trial (goal, initial configuration), network and noise.
    :param steps: environment steps of training (thesis: 0.5 M planar, 1 M TIAGo).
    :param eval_episodes: *ours*: episodes of each final evaluation (10).
    :param curve_every: *ours*: updates between learning-curve evaluations (5).
    :param curve_episodes: *ours*: episodes per learning-curve evaluation (stochastic policy, 10).
    """

    env: str
    method: Method
    std: float
    nsr: float | None
    power: float | None
    seed: int
    steps: int
    eval_episodes: int = 10
    curve_every: int = 5
    curve_episodes: int = 10
    hyperparameters: PPOHyperparameters = field(default=None)  # type: ignore[assignment]

    def __post_init__(self):
        spec = get_env_spec(self.env)
        if self.method not in ("ppo", "taas"):
            raise TaskexpError(f"unknown method {self.method!r}; choose ppo or taas")
        if self.std <= 0:
            raise TaskexpError(f"--std must be positive, got {self.std:g}")
        if self.steps <= 0:
            raise TaskexpError(f"--steps must be positive, got {self.steps}")
        if self.method == "taas" and (self.nsr is None or not 0 <= self.nsr <= 100):
            raise TaskexpError(f"TAAS needs an NSR in [0, 100] percent, got {self.nsr}")
        if self.method == "ppo":
            object.__setattr__(self, "nsr", None)
            object.__setattr__(self, "power", None)
        elif self.power is None:
            object.__setattr__(self, "power", 0.0)
        if self.hyperparameters is None:
            object.__setattr__(self, "hyperparameters", HYPERPARAMETERS[spec.name])
        for name in ("eval_episodes", "curve_every", "curve_episodes"):
            if getattr(self, name) <= 0:
                raise TaskexpError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def gamma(self) -> float:
        return get_env_spec(self.env).gamma

    @property
    def horizon(self) -> int:
        return get_env_spec(self.env).horizon

    def to_config(self) -> dict:
        """Full configuration as stored (and hashed) in the database."""
        return {"kind": "train", **asdict(self), "gamma": self.gamma, "horizon": self.horizon}

    @classmethod
    def from_config(cls, config: dict) -> "RunConfig":
        values = {k: v for k, v in config.items() if k not in ("kind", "gamma", "horizon")}
        values["hyperparameters"] = PPOHyperparameters(**values["hyperparameters"])
        return cls(**values)

    def with_changes(self, **changes) -> "RunConfig":
        return replace(self, **changes)
