"""Configuration of one learning run: the task, the method and its options, PPO's hyperparameters.

A :class:`RunConfig` is validated once, when it is built: every later consumer (trainer,
sweep, database) can rely on it. Its :meth:`~RunConfig.to_config` dict is what the results
database stores and hashes into the job key. Defaults follow the thesis' Tables A.8, A.10
and A.12 (through the environment's :class:`~taskexp.envs.EnvSpec` and the method); where
the thesis is silent the choice is marked *ours*.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from taskexp.envs import EnvSpec, check_physics, env_id, get_env_spec, split_env_id
from taskexp.errors import ConfigError, TaskexpError
from taskexp.hyperparameters import PPOHyperparameters
from taskexp.methods import OPTION_FIELDS, Method, get_method, resolve_options
from taskexp.trainers.registry import MINIBATCH, TRAINERS, default_trainer, get_trainer
from taskexp.validation import whole

EvalMode = Literal["stochastic", "deterministic"]

#: Seeds are non-negative and below 2**31: NumPy's legacy seeding (used by SB3's
#: ``set_random_seed``) takes at most 2**32 − 1, and derived seeds add offsets.
MAX_SEED = 2**31 - 1

#: Readings of PPO's advantage normalisation (the thesis does not specify it, spec A21): ``None`` is SB3's
#: (every minibatch normalised); ``rewarded-updates`` normalises only in updates with at least one rewarded
#: training episode and leaves the raw advantages elsewhere (in a sparse task an unrewarded update's
#: advantages are value-fit noise, which normalisation scales to unit size; docs/tsb.md).
ADVANTAGE_NORMALISATIONS = (MINIBATCH, "rewarded-updates")

#: Longest run accepted (environment steps); the thesis' longest is 3 M.
MAX_STEPS = 10**9

#: The fields every stored configuration holds, ``None`` included: the job keys of the runs stored
#: before any later field existed hash exactly these (job keys are a contract, ``tests/test_job_keys.py``).
#: A field added later defaults to ``None`` and is stored only where a run sets it, so it changes the
#: key of no run that does not use it.
KEYED_FIELDS = ("env", "method", "std", "seed", "steps", "nsr", "power", "bias_init", "trainer", "eval_episodes",
                "curve_every", "curve_episodes", "hyperparameters")

#: Largest initial Std accepted (the thesis' largest is 1.0). Every action is clipped to the
#: environment's action box, so a far larger Std only samples the box's corners; and the policies
#: work with the Std's log and square in float32 (the log-std parameter, the Gaussian's variance
#: σ² in log-probabilities, TAAS' task-space std √(n/m·σ² − …)): σ² overflows float32 beyond
#: ≈ 1.8·10¹⁹ and float64 beyond ≈ 1.3·10¹⁵⁴ (``--std 1e308`` ended in an OverflowError in a
#: stored failed job). 10³ keeps σ² ≤ 10⁶, far inside both ranges.
MAX_STD = 1e3


@dataclass(frozen=True)
class RunConfig:
    """One training run.

    :param env: environment name (:data:`taskexp.envs.ENVIRONMENTS`).
    :param method: method name (:data:`taskexp.methods.METHODS`).
    :param std: initial standard deviation of the policy: σ_old, the "Std" of the thesis' tables.
    :param seed: seed of the trial (reaching: goal and start), network and noise; in [0, 2**31).
    :param steps: environment steps of training (thesis: 0.5 M planar, 1 M TIAGo, 3 M shelf).
    The method's options (:data:`~taskexp.methods.OPTION_FIELDS`) are declared by the methods
    (:class:`~taskexp.methods.base.Option`: default, check, help); a run keeps those of its method and ``None``
    for the others (giving one is an error):

    :param nsr: Null Space Reduction in percent (``taas`` only).
    :param power: Jacobian power p (``taas`` only; thesis: 0).
    :param bias_init: initial bias distribution (``tsb`` only).
    :param controller_gain: ``rrl`` and ``tsb``: gain G of the base action, ``u = a + G·b``; ``None`` is
        the thesis' controller (G = 1, no gain). A labelled deviation for the shelf ablations.
    :param bias_sigma: ``tsb``: the reading of "2σ covers all goals" (``None``: covering, the default;
        ``half-extent``: spec A5's, :mod:`taskexp.methods.bias_init`).
    :param beta: ``colored``: exponent β of the noise's power spectrum 1/f^β (0 white, 1 pink, the default, 2 red).
    :param sde_sample_freq: ``gsde``: steps between resamplings of the exploration matrix (SB3's; -1, the
        default: once per episode).
    :param advantage_normalisation: :data:`ADVANTAGE_NORMALISATIONS` (``None``: SB3's per-minibatch
        normalisation; ``rewarded-updates``: only in updates with a rewarded episode; the trainers that
        implement it, :attr:`~taskexp.trainers.registry.Trainer.advantage_normalisations`: sb3).
    :param physics: the physics engine of the environment (:attr:`EnvSpec.physics`): ``None`` is
        PyBullet (the default, every run stored before issue 17; ``"pybullet"`` is stored as ``None``),
        ``"mujoco"`` the MuJoCo backend of the TIAGo tasks (docs/tiago.md).
    :param trainer: ``sb3`` (Stable-Baselines3, the reference) or ``batched`` (all seeds of a
        group in one network; :data:`~taskexp.trainers.registry.TRAINERS`); default
        :func:`~taskexp.trainers.registry.default_trainer`.
    :param eval_episodes: *ours*: episodes of each final evaluation (10).
    :param curve_every: *ours*: updates between periodic evaluations of the learning curve (20;
        the free per-update training-episode curve is recorded as well).
    :param curve_episodes: *ours*: episodes per periodic evaluation (stochastic policy, 10).
    :param hyperparameters: PPO settings; default: the environment's, as adjusted by the method.
    :param robot: the arm of an environment that takes one (:attr:`EnvSpec.robots`: ``reach``; docs/arms.md):
        ``panda``, ``kuka-iiwa``, ``tiago`` (``tiago-dual-right`` is stored as ``tiago``) or a URDF path (stored
        absolute); required there, an error elsewhere.
    :param ee_link: the end-effector link (``None``: the arm's default; ``--ee-link``).
    :param robot_sha256: SHA-256 of the URDF file of a ``robot`` path, computed here (never give it for a new
        run): stored with the run, so a changed file gives another job key, and a stored run whose file has
        changed since is refused when rebuilt (:meth:`from_config`). ``None`` for named robots.
    """

    env: str
    method: str
    std: float
    seed: int
    steps: int
    nsr: float | None = None
    power: float | None = None
    bias_init: str | None = None
    controller_gain: float | None = None
    bias_sigma: str | None = None
    beta: float | None = None
    sde_sample_freq: int | None = None
    advantage_normalisation: str | None = None
    physics: str | None = None
    trainer: str | None = None
    eval_episodes: int = 10
    curve_every: int = 20
    curve_episodes: int = 10
    hyperparameters: PPOHyperparameters = field(default=None)  # type: ignore[assignment]
    robot: str | None = None
    ee_link: str | None = None
    robot_sha256: str | None = None

    def __post_init__(self) -> None:
        self._check_robot()
        spec = get_env_spec(self.env)
        method = get_method(self.method)
        method.check_env(spec)
        for name, value in resolve_options(method, {name: getattr(self, name) for name in OPTION_FIELDS}).items():
            object.__setattr__(self, name, value)
        if not _is_number(self.std) or self.std <= 0:
            raise ConfigError("std", f"must be a positive finite number, got {self.std!r}")
        if self.std > MAX_STD:
            raise ConfigError("std", f"must be at most {MAX_STD:g} (actions are clipped to their box; a larger "
                                     f"Std overflows the policy's variance), got {self.std:g}")
        object.__setattr__(self, "std", float(self.std))
        for name, low, high in (("seed", 0, MAX_SEED), ("steps", 1, MAX_STEPS), ("eval_episodes", 1, 10**6),
                                ("curve_every", 1, 10**6), ("curve_episodes", 1, 10**6)):
            object.__setattr__(self, name, whole(name, getattr(self, name), low, high))
        object.__setattr__(self, "trainer", self._checked_trainer(spec, method))
        object.__setattr__(self, "advantage_normalisation", self._checked_advantage_normalisation())
        if self.hyperparameters is None:
            object.__setattr__(self, "hyperparameters", method.hyperparameters(spec.hyperparameters))
        elif not isinstance(self.hyperparameters, PPOHyperparameters):
            raise TaskexpError("hyperparameters must be a PPOHyperparameters")

    def _check_robot(self) -> None:
        """Canonical ``robot`` (checked by :func:`~taskexp.envs.env_id`) and, for a URDF path, its file's hash."""
        if any(value is not None and not isinstance(value, str) for value in (self.robot, self.ee_link)):
            raise TaskexpError("robot and ee_link must be strings")
        env, robot, ee_link = split_env_id(env_id(self.env, self.robot, self.ee_link))  # (env may be reach[panda])
        object.__setattr__(self, "env", env)
        object.__setattr__(self, "robot", robot)
        object.__setattr__(self, "ee_link", ee_link)
        sha = None
        if robot is not None and robot.endswith(".urdf"):
            from taskexp.robots.profile import file_sha256

            sha = file_sha256(robot)
            if self.robot_sha256 is not None and self.robot_sha256 != sha:
                raise TaskexpError(f"{robot}: the URDF has changed since this run was stored (SHA-256 "
                                   f"{self.robot_sha256[:12]}…, now {sha[:12]}…)")
        elif self.robot_sha256 is not None:
            raise TaskexpError("robot_sha256 applies only to a robot given as a URDF path")
        object.__setattr__(self, "robot_sha256", sha)

    @property
    def env_id(self) -> str:
        """The environment as the trainers build it: :attr:`env`, or ``reach[panda]`` with a robot (:func:`env_id`)."""
        return env_id(self.env, self.robot, self.ee_link)

    def _checked_trainer(self, spec: EnvSpec, method: Method) -> str:
        object.__setattr__(self, "physics", check_physics(self.env_id, self.physics))
        trainer = get_trainer(default_trainer(self.env, self.method) if self.trainer is None else self.trainer)
        refusal = trainer.why_not(spec, method)
        if refusal is not None:
            raise TaskexpError(refusal)
        return trainer.name

    def _checked_advantage_normalisation(self) -> str | None:
        """The canonical value (``None`` for SB3's ``minibatch``), after :meth:`_checked_trainer`."""
        if self.advantage_normalisation not in (None, *ADVANTAGE_NORMALISATIONS):
            raise ConfigError("advantage_normalisation", f"must be one of {', '.join(ADVANTAGE_NORMALISATIONS)}, "
                                                         f"got {self.advantage_normalisation!r}")
        if self.advantage_normalisation in (None, MINIBATCH):
            return None
        value = self.advantage_normalisation
        if value not in get_trainer(self.trainer).advantage_normalisations:
            implementing = ", ".join(name for name, trainer in TRAINERS.items()
                                     if value in trainer.advantage_normalisations)
            raise TaskexpError(f"--advantage-normalisation {value} runs only with the {implementing} trainer")
        return value

    @property
    def gamma(self) -> float:
        return get_env_spec(self.env).gamma

    @property
    def horizon(self) -> int:
        return get_env_spec(self.env).horizon

    @property
    def options(self) -> dict[str, Any]:
        """The method options of this run (only those the method uses)."""
        return {name: getattr(self, name) for name in get_method(self.method).options}

    def to_config(self) -> dict:
        """Full configuration as stored (and hashed) in the database: the :data:`KEYED_FIELDS` and every
        later field a run sets (not ``None``); the hyperparameters likewise (:meth:`PPOHyperparameters.to_config`)."""
        fields = {name: value for name, value in asdict(self).items() if name in KEYED_FIELDS or value is not None}
        fields["hyperparameters"] = self.hyperparameters.to_config()
        return {"kind": "train", **fields, "gamma": self.gamma, "horizon": self.horizon}

    @classmethod
    def from_config(cls, config: dict) -> RunConfig:
        """Rebuild a run from a stored configuration (schema-1 configurations lack ``trainer``
        and ``bias_init``: they were Stable-Baselines3 runs without a bias)."""
        values = {k: v for k, v in config.items() if k not in ("kind", "gamma", "horizon")}
        values.setdefault("trainer", "sb3")
        values["hyperparameters"] = PPOHyperparameters(**values["hyperparameters"])
        return cls(**values)


_missing = set(OPTION_FIELDS) - {field.name for field in fields(RunConfig)}
if _missing:  # a method declares an option no run could hold
    raise TypeError(f"method options without a RunConfig field: {', '.join(sorted(_missing))}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
