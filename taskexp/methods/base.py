"""What a learning method is to taskexp: the one place a ``--method`` name gets its meaning.

A :class:`Method` declares its :class:`Option` s (the fields of :class:`~taskexp.agents.config.RunConfig`
it uses, e.g. ``nsr``, ``power``, ``bias_init``: type, default, check, CLI help, label), its action
distribution in the batched trainer (:attr:`Method.batched_head`) and how its Stable-Baselines3
pieces are built. Validation of a run's options, the ``train`` / ``sweep`` CLI options and run labels
are all derived from these declarations. The built-in methods live one per module
(:mod:`~taskexp.methods.ppo`, :mod:`~taskexp.methods.taas`, ...); :mod:`taskexp.methods` holds the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.vec_env import VecEnv

    from taskexp.agents.config import RunConfig
    from taskexp.hyperparameters import PPOHyperparameters
    from taskexp.envs import EnvSpec
    from taskexp.robots import Robot

#: The action distributions of the batched trainer (:mod:`taskexp.trainers.batched`): ``gaussian``, PPO's
#: diagonal Gaussian; ``task-space``, TAAS' :class:`~taskexp.taas.distribution.TaskSpaceGaussian`;
#: ``gaussian-bias``, TSB's: that Gaussian for the residual plus a learned per-episode bias distribution;
#: ``gaussian-colored``, colored noise's: PPO's Gaussian sampled with per-agent colored noise sequences;
#: ``gaussian-sde``, gSDE's: the state-dependent Gaussian of SB3's ``StateDependentNoiseDistribution``.
BatchedHead = Literal["gaussian", "task-space", "gaussian-bias", "gaussian-colored", "gaussian-sde"]


@dataclass(frozen=True)
class Option:
    """One option of a method: a :class:`~taskexp.agents.config.RunConfig` field with everything else that
    taskexp derives from it (validation, the ``train`` and ``sweep`` CLI options, run labels).

    :param name: the :class:`RunConfig` field; ``--`` and the name with ``-`` for ``_`` is its CLI flag.
    :param kind: the type of one value on the command line: ``float``, ``int`` or ``str``. ``sweep`` takes a
        comma list (numbers: also a range, :func:`taskexp.cli.ranges.parse_values`).
    :param default: the value of a run that does not give the option (``None``: the thesis' value, not stored).
    :param check: the canonical value of a given value (or of the default); raises
        :class:`~taskexp.errors.ConfigError` naming :attr:`name` for a bad one.
    :param help: the CLI help text, without the methods that use the option and without the default.
    :param label: the part of a run's label for a value (``"NSR 50 %"``), ``""`` for none (e.g. the default).
    :param shown_default: how the CLI help names the default.
    :param sweep_default: the values of a sweep that gives no value, as CLI text (``None``: the default alone).
    :param metavar: the CLI metavar (``None``: Typer's, from :attr:`kind`).
    :param axis: whether the option is a column axis of the learning tables (one column per value, thesis
        Tables A.1–A.6: ``nsr``) rather than a variant of its method's column.
    :param variant: whether runs that differ in the option are reported apart, as variants of their method's
        column (one cell per value, ``TSB (shifted)``: ``bias_init``). Options that are neither an axis nor a
        variant (``power``, ``controller_gain``) tell only run groups of one cell apart
        (:mod:`taskexp.reporting.runs`).
    """

    name: str
    kind: type
    default: Any
    check: Callable[[Any], Any]
    help: str
    label: Callable[[Any], str]
    shown_default: str
    sweep_default: str | None = None
    metavar: str | None = None
    axis: bool = False
    variant: bool = False

    def __post_init__(self) -> None:
        if self.kind not in (float, int, str):
            raise TypeError(f"option {self.name}: kind must be float, int or str, not {self.kind!r}")
        if not self.name.isidentifier():
            raise TypeError(f"option {self.name!r}: the name must be a Python identifier (a RunConfig field)")
        if self.axis and self.variant:
            raise TypeError(f"option {self.name}: a table axis is no variant of its method's column")

    @property
    def flag(self) -> str:
        """The CLI flag, e.g. ``--bias-init``."""
        return "--" + self.name.replace("_", "-")

    def resolve(self, value: Any) -> Any:
        """The canonical value of a run that gives ``value`` (``None``: not given, the default)."""
        return self.check(self.default if value is None else value)


class Method:
    """A learning method: PPO with some action distribution, base controller or bias.

    Subclasses set the class attributes and override :meth:`policy` (and, for methods that
    change the environment's action or observation, :meth:`wrap_env`; for methods with
    their own training loop, :meth:`algorithm`, :meth:`prepare_evaluation` and :meth:`result_rows`).

    :cvar name: the ``--method`` name.
    :cvar label: the method in run labels and reports (``TAAS``, ``colored noise``).
    :cvar help: one line for the CLI help.
    :cvar declared_options: the options this method uses, in label order.
    :cvar batched_head: the batched trainer's action distribution (:data:`BatchedHead`); ``None``: the batched
        trainer cannot run the method (:mod:`taskexp.trainers.registry`).
    :cvar batched_default: whether a run the batched trainer can run gets it unless told otherwise
        (:func:`~taskexp.trainers.registry.default_trainer`); ``False``: the SB3 trainer stays the default.
    """

    name: ClassVar[str]
    label: ClassVar[str]
    help: ClassVar[str]
    declared_options: ClassVar[tuple[Option, ...]] = ()
    batched_head: ClassVar[BatchedHead | None] = None
    batched_default: ClassVar[bool] = True

    # --------------------------------------------------------------- configuration
    @property
    def options(self) -> tuple[str, ...]:
        """Names of the run-configuration options this method uses."""
        return tuple(option.name for option in self.declared_options)

    @property
    def defaults(self) -> dict[str, Any]:
        """This method's options with their default values."""
        return {option.name: option.default for option in self.declared_options}

    @property
    def axes(self) -> tuple[str, ...]:
        """Names of this method's options that are table axes (:attr:`Option.axis`)."""
        return tuple(option.name for option in self.declared_options if option.axis)

    @property
    def cell_options(self) -> tuple[Option, ...]:
        """This method's options that tell its runs apart in reports, in label order: its table axes and its
        variants (:attr:`Option.axis`, :attr:`Option.variant`)."""
        return tuple(option for option in self.declared_options if option.axis or option.variant)

    def resolve(self, given: Mapping[str, Any]) -> dict[str, Any]:
        """This method's options for a run: the canonical given value (``None`` or missing: the default),
        checked by the option's :attr:`Option.check`. Options of other methods are not looked at
        (:func:`taskexp.methods.resolve_options` refuses them)."""
        return {option.name: option.resolve(given.get(option.name)) for option in self.declared_options}

    def hyperparameters(self, defaults: PPOHyperparameters) -> PPOHyperparameters:
        """This method's PPO hyperparameters, given the environment's defaults (unchanged by default)."""
        return defaults

    def check_env(self, spec: EnvSpec) -> None:
        """Raise :class:`TaskexpError` if this method cannot run on the environment ``spec``."""

    def describe(self, options: Mapping[str, Any]) -> str:
        """A short label of a configuration of this method, e.g. ``TAAS, NSR 50 %``: :attr:`label` and the
        :attr:`Option.label` of each option (missing ones at their default)."""
        parts = [option.label(options.get(option.name, option.default)) for option in self.declared_options]
        return ", ".join([self.label, *(part for part in parts if part)])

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

    def gaussian_policy(self, config: RunConfig) -> tuple[type, dict[str, Any]]:
        """PPO's diagonal Gaussian with the thesis' network (:class:`~taskexp.taas.policy.UniformInitPolicy`),
        σ initialised to the run's Std: the policy of ``ppo`` and ``gsde``."""
        from taskexp.taas.policy import UniformInitPolicy

        return UniformInitPolicy, dict(self.network(config), std=config.std)

    def __repr__(self) -> str:
        return f"<method {self.name}>"
