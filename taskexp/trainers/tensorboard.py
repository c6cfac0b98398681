"""TensorBoard event logs of learning runs (``taskexp train/sweep --tensorboard DIR``, issue 19).

Each run writes one event log in a directory of its own, ``DIR/<env>/<cell>/seed<seed>`` (:func:`run_name`:
the cell is the method, Std and whatever else tells the run's configuration apart, all filesystem-safe), with
Stable-Baselines3's scalar names, x axis = environment steps. At step ``k·E·T`` (after rollout k of E
episodes of T steps):

* ``rollout/ep_rew_mean``, ``rollout/ep_len_mean``: the mean return and length of rollout k's training
  episodes, i.e. the stored ``train_curve`` point of step ``(k − 1)·E·T`` (that row names the steps *before*
  the rollout); ``rollout/performance``: its discounted return;
* ``train/loss``, ``train/policy_gradient_loss``, ``train/value_loss``, ``train/entropy_loss``,
  ``train/approx_kl``, ``train/clip_fraction``, ``train/explained_variance`` and ``train/std`` (where the
  policy has SB3's ``log_std``) of update k, which trained on rollout k: SB3's ``PPO.train`` definitions;
* ``eval/mean_reward``, ``eval/mean_ep_length``, ``eval/performance``, ``eval/success`` (0 or 1: the
  evaluation's verdict), ``eval/rms_action_norm``: the periodic evaluation (the stored ``curve`` point of
  that step; the first at step 0).

The logs are a view of a run, not part of it: the directory is no field of the configuration (the job key),
a run logs the same numbers with or without it, and a stored run that is reused writes nothing.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.agents.config import RunConfig

#: Tags the batched trainer writes after each update (the SB3 trainer: what SB3's ``PPO.train`` records).
TRAIN_TAGS = ("train/loss", "train/policy_gradient_loss", "train/value_loss", "train/entropy_loss",
              "train/approx_kl", "train/clip_fraction", "train/explained_variance")

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def _safe(text: str) -> str:
    return _UNSAFE.sub("_", text).strip("._") or "_"


def _value(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def run_name(config: RunConfig) -> Path:
    """The run's directory below ``--tensorboard DIR``: ``<env>/<cell>/seed<seed>``, e.g.
    ``tiago-reach-v1/taas_std1_nsr50/seed3``. The cell names the method, the Std, the method's options that
    differ from their defaults, and the physics, trainer and steps where they are not the defaults."""
    from taskexp.agents.config import default_trainer
    from taskexp.envs import get_env_spec
    from taskexp.methods import get_method

    env = config.env
    if config.robot is not None:
        env += "-" + Path(config.robot).stem + (f"-{config.ee_link}" if config.ee_link else "")
    defaults = get_method(config.method).defaults
    parts = [config.method, f"std{_value(float(config.std))}"]
    parts += [f"{name.replace('_', '-')}{_value(value)}" for name, value in config.options.items()
              if value is not None and value != defaults.get(name)]
    if config.advantage_normalisation is not None:
        parts.append(config.advantage_normalisation)
    if config.physics is not None:
        parts.append(config.physics)
    if config.trainer != default_trainer(config.env, config.method):
        parts.append(str(config.trainer))
    if config.steps != get_env_spec(config.env).steps:
        parts.append(f"steps{config.steps}")
    return Path(_safe(env)) / _safe("_".join(parts)) / f"seed{config.seed}"


def run_directory(root: str | Path, config: RunConfig) -> Path:
    """``root / run_name(config)``, created."""
    directory = Path(root) / run_name(config)
    directory.mkdir(parents=True, exist_ok=True)
    return directory


def rollout_scalars(mean_return: float, performance: float, horizon: int) -> dict[str, float]:
    """The ``rollout/*`` scalars of one update's training episodes (a ``train_curve`` point)."""
    return {"rollout/ep_rew_mean": mean_return, "rollout/ep_len_mean": float(horizon),
            "rollout/performance": performance}


def eval_scalars(point: dict, horizon: int) -> dict[str, float]:
    """The ``eval/*`` scalars of a periodic evaluation (an :class:`~taskexp.agents.evaluation.Evaluation` dict)."""
    return {"eval/mean_reward": point["mean_return"], "eval/mean_ep_length": float(horizon),
            "eval/performance": point["performance"], "eval/success": float(point["success"]),
            "eval/rms_action_norm": point["rms_action_norm"]}


def sb3_logger(root: str | Path, config: RunConfig):
    """An SB3 logger that writes the run's event log (``configure(dir, ["tensorboard"])``)."""
    from stable_baselines3.common.logger import configure

    return configure(str(run_directory(root, config)), ["tensorboard"])


class SB3Log:
    """The SB3 trainer's event log (or nothing, without a directory): SB3's logger (:func:`sb3_logger`) set on
    the model, dumped by the trainer's callback once per update (:attr:`log_interval` switches SB3's own dumps
    off: they would put update k's ``train/*`` at the steps of rollout k + 1)."""

    def __init__(self, root: str | Path | None, config: RunConfig, model):
        self.logger = None if root is None else sb3_logger(root, config)
        if self.logger is not None:
            model.set_logger(self.logger)
        self.log_interval: int | None = 1 if self.logger is None else None

    def record(self, scalars: dict[str, float]) -> None:
        for tag, value in scalars.items() if self.logger is not None else ():
            self.logger.record(tag, value)  # type: ignore[union-attr]  # (no scalars without a logger)

    def dump(self, step: int, update_done: bool = False) -> None:
        """Write what was recorded at ``step``; ``update_done``: at a rollout's start, with what SB3's update
        recorded (none before the first rollout, step 0: nothing to write)."""
        if self.logger is not None and (step or not update_done):
            self.logger.dump(step)

    def close(self, step: int) -> None:
        """The last update's scalars, then close."""
        if self.logger is not None:
            self.logger.dump(step)
            self.logger.close()


class EventLogs:
    """The batched trainer's event logs, one :class:`EventLog` per run of the group (none without a directory)."""

    def __init__(self, root: str | Path | None, configs):
        self.logs = [] if root is None else [EventLog(root, config) for config in configs]

    def __bool__(self) -> bool:
        return bool(self.logs)

    def write(self, step: int, scalars: list[dict[str, float]] | None) -> None:
        """Run i's ``scalars[i]`` at ``step``."""
        for log, values in zip(self.logs, scalars or [], strict=False):
            log.write(step, values)

    def close(self) -> None:
        for log in self.logs:
            log.close()


class EventLog:
    """One run's event log written directly (the batched trainer): ``torch.utils.tensorboard.SummaryWriter``."""

    def __init__(self, root: str | Path, config: RunConfig):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(run_directory(root, config)))

    def write(self, step: int, scalars: dict[str, float]) -> None:
        for tag, value in scalars.items():
            self.writer.add_scalar(tag, float(value), step)

    def close(self) -> None:
        self.writer.close()
