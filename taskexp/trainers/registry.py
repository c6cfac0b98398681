"""Trainer registry: which trainer runs what, how a sweep's jobs become its tasks, and running them.

Every decision about trainers goes through a :class:`Trainer` of :data:`TRAINERS`: the checks and the
default of :class:`~taskexp.agents.config.RunConfig` (:meth:`Trainer.why_not`, :func:`default_trainer`),
a sweep's tasks (:meth:`Trainer.plan`, from :func:`taskexp.jobs.sweep.plan_tasks`), the executors
(:func:`task_trainer`, :meth:`Trainer.run`) and :func:`taskexp.trainers.train`.

A trainer names its training function as an entry point (``module:function``, as an environment names
its vector environment), so this registry stays light: the checks need neither torch nor SB3, and the
trainer modules (which build on :class:`RunConfig`) are imported only to run.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from taskexp.envs import EnvSpec, batched_env_names, get_env_spec
from taskexp.errors import ConfigError, TaskexpError
from taskexp.methods import METHODS, Method, get_method
from taskexp.trainers.rows import ProgressFn, ResultRows

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.agents.config import RunConfig

Member = tuple[int, dict]  # (job id, stored job configuration)

#: PPO's advantage normalisation as SB3 does it (every minibatch); :data:`ADVANTAGE_NORMALISATIONS` of
#: :mod:`taskexp.agents.config` lists the readings a run may name.
MINIBATCH = "minibatch"


@dataclass(frozen=True)
class Trainer:
    """A trainer: what executes learning runs (:mod:`taskexp.trainers`).

    :param name: the ``--trainer`` name, stored in every run's configuration.
    :param help: one line for the CLI help.
    :param entry_point: ``module:function`` that trains; see :meth:`run` for its signature.
    :param advantage_normalisations: the readings of ``--advantage-normalisation`` it implements.
    """

    name: str
    help: str
    entry_point: str
    advantage_normalisations: tuple[str, ...] = (MINIBATCH,)

    def why_not(self, spec: EnvSpec, method: Method) -> str | None:
        """Why this trainer cannot run ``method`` on the environment ``spec``, or ``None`` where it can."""
        return None

    def supports(self, spec: EnvSpec, method: Method) -> bool:
        """Whether this trainer runs ``method`` on the environment ``spec`` (:meth:`why_not` says why not)."""
        return self.why_not(spec, method) is None

    def default_for(self, spec: EnvSpec, method: Method) -> bool:
        """Whether a run of ``method`` on ``spec`` gets this trainer unless told otherwise (where it is first
        in :data:`DEFAULT_ORDER`): wherever it runs it."""
        return self.supports(spec, method)

    def plan(self, jobs: Sequence[Member], workers: int) -> list[list[Member]]:
        """This trainer's jobs of a sweep as executor tasks (here: one task a job)."""
        return [[job] for job in jobs]

    def load(self) -> Callable:
        """The training function of :attr:`entry_point`; a one-line error where its module cannot be imported."""
        return _load(self.entry_point, f"the {self.name} trainer")

    def run(self, configs: Sequence[RunConfig], progress: ProgressFn | None = None, save_policy: bool = False,
            tensorboard: str | None = None) -> list[ResultRows]:
        """Train ``configs`` (one task; :meth:`plan` made it); one list of result rows per configuration.

        The entry point is called as ``f(config, progress, save_policy=..., tensorboard=...)`` and returns
        the rows of that run; ``save_policy``: with a last ``policy`` row carrying the final policy's bytes;
        ``tensorboard``: the directory of the runs' TensorBoard event logs.
        """
        if len(configs) != 1:
            raise TaskexpError(f"the {self.name} trainer runs one run per task, not {len(configs)}")
        return [self.load()(configs[0], progress, save_policy=save_policy, tensorboard=tensorboard)]


@dataclass(frozen=True)
class GroupTrainer(Trainer):
    """A trainer that runs a group of runs as one task, one agent a run (:mod:`taskexp.trainers.batched`):
    on the environments with a :attr:`EnvSpec.group_size`, for the methods with a
    :attr:`Method.batched_head`.

    :param planner: ``module:function`` that cuts jobs into groups, ``f(jobs, workers=...)``.
    """

    planner: str = ""

    @staticmethod
    def envs() -> tuple[str, ...]:
        """The environments it runs."""
        return batched_env_names()

    @staticmethod
    def methods() -> tuple[str, ...]:
        """The methods it runs."""
        return tuple(method.name for method in METHODS.values() if method.batched_head is not None)

    def why_not(self, spec: EnvSpec, method: Method) -> str | None:
        if method.batched_head is None:
            methods = ", ".join(self.methods())
            return f"the {self.name} trainer cannot run method {method.name} (it runs with: {methods})"
        if spec.group_size is None:
            return f"the {self.name} trainer runs only on {', '.join(self.envs())}, not {spec.name}"
        return None

    def default_for(self, spec: EnvSpec, method: Method) -> bool:
        """Where it runs it, unless the method keeps the SB3 trainer as its default (:attr:`Method.batched_default`)."""
        return method.batched_default and self.supports(spec, method)

    @staticmethod
    def default_methods() -> tuple[str, ...]:
        """The methods it runs by default (:meth:`default_for`)."""
        return tuple(method.name for method in METHODS.values()
                     if method.batched_head is not None and method.batched_default)

    def plan(self, jobs: Sequence[Member], workers: int) -> list[list[Member]]:
        """Groups sized for ``workers`` (:attr:`planner`), largest first."""
        return _load(self.planner, f"the {self.name} trainer")(list(jobs), workers=max(workers, 1))

    def run(self, configs: Sequence[RunConfig], progress: ProgressFn | None = None, save_policy: bool = False,
            tensorboard: str | None = None) -> list[ResultRows]:
        """Train ``configs`` as one group: the entry point is called as ``f(configs, progress, save_policy=...,
        tensorboard=...)`` and returns one list of rows per configuration."""
        return self.load()(list(configs), progress, save_policy=save_policy, tensorboard=tensorboard)


def _load(entry_point: str, what: str) -> Callable:
    module, _, function = entry_point.partition(":")
    try:
        return getattr(importlib.import_module(module), function)
    except ImportError as exc:
        raise TaskexpError(f"this task needs {what} ({module}.{function}), which is not available: {exc}") from None


SB3 = Trainer("sb3", "one Stable-Baselines3 PPO per run, the reference", "taskexp.trainers.sb3:train",
              advantage_normalisations=(MINIBATCH, "rewarded-updates"))
BATCHED = GroupTrainer("batched", "all seeds of a group in one network", "taskexp.trainers.batched:train_group",
                       planner="taskexp.trainers.batched:plan_groups")

#: The trainers by name.
TRAINERS: dict[str, Trainer] = {trainer.name: trainer for trainer in (SB3, BATCHED)}

#: Which trainer a run gets unless told: the first of these that supports it (the batched trainer where it
#: runs, as it is faster; else the reference).
DEFAULT_ORDER = (BATCHED, SB3)


def get_trainer(name: object) -> Trainer:
    """The trainer ``name``; a one-line :class:`ConfigError` for ``trainer`` otherwise."""
    if not isinstance(name, str) or name not in TRAINERS:
        raise ConfigError("trainer", f"must be one of {', '.join(TRAINERS)}, got {name!r}")
    return TRAINERS[name]


def default_trainer(env: str, method: str) -> str:
    """The trainer a run of ``method`` on ``env`` uses unless told otherwise (:data:`DEFAULT_ORDER`)."""
    spec, chosen = get_env_spec(env), get_method(method)
    return next(trainer.name for trainer in DEFAULT_ORDER if trainer.default_for(spec, chosen))


def trainer_help() -> str:
    """``name (help) or ...`` of every trainer and how the default is chosen, for the CLI help."""
    return (" or ".join(f"{trainer.name} ({trainer.help})" for trainer in TRAINERS.values())
            + f"; default: {BATCHED.name} where it runs the environment ({', '.join(BATCHED.envs())}) and the "
              f"method ({', '.join(BATCHED.default_methods())}), else {SB3.name}.")


def task_trainer(configs: Sequence[dict]) -> Trainer:
    """The trainer of a task of stored train configurations: the one they all name (a lone configuration
    that names none is of schema 1, an sb3 run); a task of several that names none goes to the group trainer."""
    names = {config.get("trainer") for config in configs}
    if len(names) != 1:
        raise TaskexpError(f"jobs of the trainers {', '.join(sorted(map(str, names)))} cannot run as one task")
    (name,) = names
    if name is None:
        return BATCHED if len(configs) > 1 else SB3
    return get_trainer(name)


def train(config: RunConfig, progress: ProgressFn | None = None, save_policy: bool = False,
          tensorboard: str | None = None) -> ResultRows:
    """Run ``config`` with its trainer (a group trainer's run alone is a group of one)."""
    return get_trainer(config.trainer).run([config], progress, save_policy=save_policy, tensorboard=tensorboard)[0]
