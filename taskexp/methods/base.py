"""What a learning method is to taskexp: the one place a ``--method`` name gets its meaning.

A :class:`Method` names the options of :class:`~taskexp.agents.config.RunConfig` it uses
(``nsr``, ``power``, ``bias_init``), their defaults and checks, the trainers that support it,
and how its Stable-Baselines3 pieces are built. The built-in methods live one per module
(:mod:`~taskexp.methods.ppo`, :mod:`~taskexp.methods.taas`, ...); :mod:`taskexp.methods`
holds the registry.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from taskexp.errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.vec_env import VecEnv

    from taskexp.agents.config import RunConfig
    from taskexp.agents.hyperparameters import PPOHyperparameters
    from taskexp.envs import EnvSpec
    from taskexp.robots import Robot

#: The method-specific fields of a run configuration (``None`` where a method does not use them).
OPTION_FIELDS = ("nsr", "power", "bias_init", "controller_gain", "bias_sigma", "beta", "sde_sample_freq")


class Method:
    """A learning method: PPO with some action distribution, base controller or bias.

    Subclasses set the class attributes and override :meth:`policy` (and, for methods that
    change the environment's action or observation, :meth:`wrap_env`; for methods with
    their own training loop, :meth:`algorithm`, :meth:`prepare_evaluation` and :meth:`result_rows`).

    :cvar name: the ``--method`` name.
    :cvar help: one line for the CLI help.
    :cvar defaults: the options this method uses, with their default values.
    :cvar trainers: the trainers that can run it (``sb3``, ``batched``).
    :cvar batched_head: the batched trainer's action distribution (``gaussian``: PPO's diagonal Gaussian,
        ``task-space``: TAAS; :class:`~taskexp.trainers.batched.BatchedPolicy`); ``None`` where
        ``batched`` is not among the trainers.
    """

    name: ClassVar[str]
    help: ClassVar[str]
    defaults: ClassVar[dict[str, Any]] = {}
    trainers: ClassVar[tuple[str, ...]] = ("sb3",)
    batched_head: ClassVar[str | None] = None

    # --------------------------------------------------------------- configuration
    @property
    def options(self) -> tuple[str, ...]:
        """Names of the run-configuration options this method uses."""
        return tuple(self.defaults)

    def resolve_options(self, given: dict[str, Any]) -> dict[str, Any]:
        """All of :data:`OPTION_FIELDS`: given values (``None`` = default) for this method's
        options, ``None`` for the others; an option given that this method does not use is an error."""
        resolved: dict[str, Any] = {}
        for field in OPTION_FIELDS:
            value = given.get(field)
            if field in self.defaults:
                resolved[field] = self.defaults[field] if value is None else value
            elif value is not None:
                users = ", ".join(m.name for m in _registered() if field in m.defaults) or "no method"
                raise ConfigError(field, f"does not apply to method {self.name} (only to {users})")
            else:
                resolved[field] = None
        self.check_options(resolved)
        return resolved

    def check_options(self, options: dict[str, Any]) -> None:
        """Validate the values of this method's options (raise :class:`TaskexpError`); a check may
        replace a value by its canonical form in ``options`` (e.g. the thesis' value by ``None``)."""

    def hyperparameters(self, defaults: PPOHyperparameters) -> PPOHyperparameters:
        """This method's PPO hyperparameters, given the environment's defaults (unchanged by default)."""
        return defaults

    def check_env(self, spec: EnvSpec) -> None:
        """Raise :class:`TaskexpError` if this method cannot run on the environment ``spec``."""

    # --------------------------------------------------------------- SB3 building blocks
    def policy(self, config: RunConfig, robot: Robot) -> tuple[type, dict[str, Any]]:
        """The SB3 policy class and its ``policy_kwargs`` for a run."""
        raise NotImplementedError

    def wrap_env(self, vec_env: VecEnv, config: RunConfig) -> VecEnv:
        """The environment the policy acts in (unchanged by default; residual methods add a base action)."""
        return vec_env

    def prepare_evaluation(self, vec_env: VecEnv, model: Any, deterministic: bool) -> None:
        """Set up an evaluation environment (built by :meth:`wrap_env`) before ``model`` is evaluated on it.

        Called before every evaluation (periodic curve points and the final ones); nothing by
        default. TSB sets how evaluation episodes draw their bias target: ``x ~ φ(·|c)`` for the
        stochastic evaluation, ``μ(c)`` for the deterministic one.
        """

    def result_rows(self, model: Any) -> list[tuple[str, dict]]:
        """Result rows beyond the common ones, from the trained ``model`` (none by default; TSB: ``bias``)."""
        return []

    def algorithm(self) -> type:
        """The SB3 algorithm class (stock ``PPO`` by default)."""
        from stable_baselines3 import PPO

        return PPO

    def algorithm_kwargs(self, config: RunConfig) -> dict[str, Any]:
        """Further keyword arguments of the SB3 algorithm for a run (none by default; gSDE: ``use_sde``)."""
        return {}

    def network(self, config: RunConfig) -> dict[str, Any]:
        """``policy_kwargs`` shared by all our policies: the thesis networks and initialisation (Table A.8)."""
        import torch.nn as nn

        hp = config.hyperparameters
        return dict(net_arch=dict(pi=[hp.policy_hidden] * hp.hidden_layers, vf=[hp.value_hidden] * hp.hidden_layers),
                    activation_fn=nn.ReLU, init_uniform=hp.init_uniform)

    def describe(self, options: dict[str, Any]) -> str:
        """A short label of a configuration of this method, e.g. ``TAAS, NSR 50 %``."""
        return self.name.upper()

    def __repr__(self) -> str:
        return f"<method {self.name}>"


def _registered() -> list[Method]:
    from taskexp.methods import METHODS

    return list(METHODS.values())
