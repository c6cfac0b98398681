"""Local and global task-space entropy measurement (thesis §4.6.1–4.6.2, Figs. 4.5–4.8).

A measurement is described by an :class:`EntropySpec` (what the results database hashes)
and produces one :class:`EntropyRow`. All configurations and samples are processed as
arrays; the only Python loop is over the time steps of the global rollout.

Random streams: the joint configurations come from ``default_rng(seed)`` and the noise
from ``default_rng([seed, 1])``, so every method measured with the same seed sees exactly
the same configurations.

Norm scaling of the Jacobian methods (``EntropySpec.norm_scaling``): ``mean`` (default) fixes
one σ_v per method so that ``E‖u‖²`` is the requested value on average over the C
configurations (local: the measured ones; global: the C start configurations); ``per-config``
makes it exact at every configuration (and, globally, at every step).

Colored noise (``colored``, docs/entropy.md § "Colored noise"): per step the law of ``joint`` at the same σ;
``horizon`` is the length of its episodes (locally: the sequences whose first step is measured; globally: the
rollouts, each joint driven by one sequence of the rollout's length).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cache
from typing import cast

import numpy as np

from taskexp import validation as check
from taskexp.errors import ConfigError
from taskexp.exploration.colored import ColoredActionNoise
from taskexp.exploration.gaussian import fitted_gaussian_entropy, gaussian_entropy_of_covariance, histogram_entropy
from taskexp.exploration.limits import BETA, NSR, POWER
from taskexp.exploration.noise import NORM_SCALINGS, ActionNoise, JointSpaceNoise, TaskSpaceNoise
from taskexp.robots import Robot
from taskexp.stats import mean_and_ci95

SAMPLING_METHODS = ("joint", "jacobian", "taas", "colored")
SCOPES = ("local", "global")
MAX_ABS_POWER = POWER.high
"""Largest |p| measured: :data:`taskexp.exploration.limits.POWER` (learning's limit too)."""
MAX_NORM = 1e6
"""Largest ``E‖u‖²`` measured: far beyond the action limits of every robot (where all actions are clipped),
and small enough that the variances derived from it stay finite."""
MAX_DRAWS = 10**7
"""Most end-effector positions one measurement draws (C·S locally, C·S·horizon globally; the thesis: 10⁴
and 9·10⁴), which bounds its memory (an array of 3-D positions: 240 MB)."""
MAX_BINS = 10**6
"""Most histogram cells of a global measurement (the thesis: 400)."""


@dataclass(frozen=True)
class EntropySpec:
    """One entropy measurement, validated when it is built.

    :param env: environment name (its robot is measured); with a robot its :func:`taskexp.envs.env_id`
        (``reach[panda]``, ``reach[/abs/arm.urdf]``; docs/arms.md).
    :param method: ``joint`` (isotropic joint noise), ``jacobian`` (method of power p on
        isotropic task noise), ``taas`` (p = 0 with Null Space Reduction, eq. 4.5) or ``colored``
        (joint noise correlated over each episode with spectrum 1/f^β, the ``colored`` learning method's).
    :param power: p for ``jacobian`` (|p| ≤ 20, :data:`~taskexp.exploration.limits.POWER`) and ``taas``
        (default 0), ``None`` for ``joint`` and ``colored``.
    :param nsr: Null Space Reduction in percent (``taas`` only, in [0, 100]), else ``None``.
    :param scope: ``local`` (one step from each configuration) or ``global`` (rollouts).
    :param norm: requested mean squared action norm ``E‖u‖²`` before clipping, in (0, 10⁶]
        (:data:`MAX_NORM`).
    :param configs: number of random joint configurations C (C·S, or C·S·horizon, at most :data:`MAX_DRAWS`).
    :param samples: actions per configuration S (local: at least m + 1 for an m-dimensional task space,
        :func:`min_local_samples`) or trajectories per start (global, at least 1).
    :param seed: seed of configurations and noise, in [0, 2³² − 1] (:data:`taskexp.validation.MAX_SEED`).
    :param horizon: steps per trajectory (global), the episode length of ``colored`` noise (both scopes;
        C·S·horizon noise steps are drawn); else ``None``.
    :param bins: histogram cells over the workspace (global only, else ``None``).
    :param norm_scaling: how σ_v of a ``jacobian`` method meets ``norm``
        (:func:`taskexp.exploration.noise.task_std_for_norm`): ``mean`` (default, the thesis'
        reading: one σ_v, ``E‖u‖²`` exact on average over the C configurations) or ``per-config``
        (exact at every configuration). ``None`` for ``joint`` and ``taas``, whose σ does not
        depend on the configuration (a value given for them is dropped).
    :param robot_sha256: SHA-256 of the URDF file of an ``env`` on a URDF path, set here (stored, so that a
        changed file is another measurement); ``None`` otherwise and then not stored.
    :param beta: the spectral exponent β of ``colored`` (in [0, 2], :data:`~taskexp.exploration.limits.BETA`);
        ``None`` for the other methods and then not stored (their keys are those from before it existed).
    """

    env: str
    method: str
    power: float | None
    nsr: float | None
    scope: str
    norm: float
    configs: int
    samples: int
    seed: int
    horizon: int | None = None
    bins: int | None = None
    norm_scaling: str | None = None
    robot_sha256: str | None = None
    beta: float | None = None

    def __post_init__(self):
        from taskexp.envs import get_env_spec, split_env_id

        get_env_spec(self.env)
        _, robot, _ = split_env_id(self.env)
        if robot is not None and robot.endswith(".urdf"):
            from taskexp.robots.profile import file_sha256

            object.__setattr__(self, "robot_sha256", file_sha256(robot))
        else:
            object.__setattr__(self, "robot_sha256", None)
        if self.method not in SAMPLING_METHODS:
            raise ConfigError("method", f"must be one of {', '.join(SAMPLING_METHODS)}, got {self.method!r}")
        if self.scope not in SCOPES:
            raise ConfigError("scope", f"must be local or global, got {self.scope!r}")
        check.number("norm", self.norm, high=MAX_NORM, positive=True)
        check.whole("configs", self.configs, 1, MAX_DRAWS)
        check.whole("samples", self.samples, 1, MAX_DRAWS)
        if self.scope == "local" and self.samples < min_local_samples(self.env):
            low = min_local_samples(self.env)
            raise ConfigError("samples", f"must be at least {low} for the local scope: a Gaussian fitted to S "
                                         f"end-effector positions in {low - 1} dimensions has a singular covariance "
                                         f"(entropy -inf) unless S > {low - 1}; got {self.samples}")
        check.seed(self.seed)
        draws = self.configs * self.samples
        if self.scope == "global" or self.method == "colored":
            draws *= check.whole("horizon", self.horizon, 1, MAX_DRAWS)
        elif self.horizon is not None:
            raise ConfigError("horizon", "applies to the global scope and colored noise only")
        if self.scope == "global":
            check.whole("bins", self.bins, 1, MAX_BINS)
        elif self.bins is not None:
            raise ConfigError("bins", "apply to the global scope only")
        if draws > MAX_DRAWS:
            factors = "× configs × horizon" if self.horizon is not None else "× configs"
            raise ConfigError("samples", f"{factors} = {draws:,} end-effector positions, more than {MAX_DRAWS:,}")
        self._check_method_options()

    def _check_method_options(self) -> None:
        if self.method in ("joint", "colored") and (self.power is not None or self.nsr is not None):
            raise ConfigError("power", f"and nsr do not apply to {self.method} noise")
        if self.method == "jacobian" and self.nsr is not None:
            raise ConfigError("nsr", "applies to taas only, not to a pure Jacobian method")
        if self.method == "taas":
            self._check_nsr()
        if self.method in ("jacobian", "taas"):
            object.__setattr__(self, "power", POWER.check(self.power))
        if self.method == "colored":
            if self.beta is None:
                raise ConfigError("beta", "is required for colored noise")
            object.__setattr__(self, "beta", BETA.check(self.beta))
        elif self.beta is not None:
            raise ConfigError("beta", f"applies to colored noise only, not to {self.method}")
        self._check_norm_scaling()

    def _check_nsr(self) -> None:
        if self.nsr is None:
            raise ConfigError("nsr", "is required for taas")
        object.__setattr__(self, "nsr", NSR.check(self.nsr))
        if self.power is None:
            object.__setattr__(self, "power", 0.0)

    def _check_norm_scaling(self) -> None:
        if self.method != "jacobian":
            object.__setattr__(self, "norm_scaling", None)
        elif self.norm_scaling is None:
            object.__setattr__(self, "norm_scaling", "mean")
        elif self.norm_scaling not in NORM_SCALINGS:
            raise ConfigError("norm_scaling", f"must be one of {', '.join(NORM_SCALINGS)}, "
                                                     f"got {self.norm_scaling!r}")

    def to_config(self) -> dict:
        """The stored (and hashed) configuration. ``norm_scaling``, ``robot_sha256`` and ``beta`` are left out
        where they do not apply, so that the measurements stored before they existed keep their keys."""
        config = {"kind": "entropy", **asdict(self)}
        for name in ("norm_scaling", "robot_sha256", "beta"):
            if config[name] is None:
                del config[name]
        return config


def stored_norm_scaling(config: dict) -> str | None:
    """The norm scaling of a stored entropy configuration. Jacobian-method rows stored before the
    option existed were scaled per configuration; joint and TAAS rows have none."""
    if config.get("method") != "jacobian":
        return None
    return config.get("norm_scaling") or "per-config"


def min_local_samples(env: str) -> int:
    """Fewest actions per configuration of a local measurement on ``env``: m + 1 for its m-dimensional
    task space (S ≤ m fitted positions span at most an (S − 1)-dimensional plane: a singular covariance)."""
    return _task_dimension(env) + 1


@cache
def _task_dimension(env: str) -> int:
    return robot_for_env(env).m


def finite_or_none(value: float | None) -> float | None:
    """``value`` as a float, or ``None`` where it is missing or not finite (stored and printed as JSON ``null``)."""
    if value is None or not math.isfinite(value):
        return None
    return float(value)


@dataclass(frozen=True)
class EntropyRow:
    """Result of one measurement (the keys of ``taskexp entropy --json``).

    A value that is not finite is ``None`` (JSON ``null``, ``–`` in tables): an entropy of ``-inf``
    where every end-effector position coincides (an E‖u‖² so small that the steps vanish in float64),
    a ``ci95`` of one configuration, a closed form of a singular covariance. So the stored rows and
    ``--json`` are strict JSON (no ``NaN``/``Infinity``).
    """

    method: str
    power: float | None
    nsr: float | None
    scope: str
    norm: float
    rms_action_norm: float | None
    entropy: float | None
    ci95: float | None
    analytic: float | None

    def __post_init__(self) -> None:
        for name in ("rms_action_norm", "entropy", "ci95", "analytic"):
            object.__setattr__(self, name, finite_or_none(getattr(self, name)))

    def to_dict(self) -> dict:
        return asdict(self)


def robot_for_env(env: str) -> Robot:
    """The kinematic model of ``env``'s robot (with the environment's control period)."""
    from taskexp.envs import get_env_spec
    from taskexp.robots import load

    spec = get_env_spec(env)
    if spec.robots:  # reach[panda]: the arm of its profile (docs/arms.md), at 25 Hz
        from taskexp.envs import split_env_id
        from taskexp.robots.profile import arm_profile

        _, robot, ee_link = split_env_id(env)
        return arm_profile(robot or "", ee_link).robot()
    return load(spec.robot, **dict(spec.robot_options))


def make_noise(spec: EntropySpec, robot: Robot, jacobian: np.ndarray, reference: np.ndarray | None = None
               ) -> ActionNoise:
    """The noise model of ``spec`` at the given Jacobians, scaled to ``E‖u‖² = norm``.

    :param reference: the Jacobians whose mean ``Σ s_i^{2p}`` fixes σ_v of a Jacobian method
        under ``mean`` scaling (the measurement's C configurations; default ``jacobian``).
    """
    if spec.method == "joint":
        return JointSpaceNoise.for_mean_squared_norm(spec.norm, robot.n)
    if spec.method == "colored":  # (beta and horizon are set for colored noise: EntropySpec.__post_init__)
        return ColoredActionNoise(float(np.sqrt(spec.norm / robot.n)), cast(float, spec.beta), cast(int, spec.horizon))
    # (power and norm_scaling are set for a Jacobian method, nsr for TAAS: EntropySpec.__post_init__)
    if spec.method == "jacobian":
        return TaskSpaceNoise.for_mean_squared_norm(jacobian, cast(float, spec.power), spec.norm,
                                                    cast(str, spec.norm_scaling), reference)
    std_old = float(np.sqrt(spec.norm / robot.n))  # taas: E‖u‖² = n σ_old²
    return TaskSpaceNoise.null_space_reduction(robot.n, robot.m, std_old, cast(float, spec.nsr))


def _rms(actions: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(actions**2, axis=-1))))


def measure_local(spec: EntropySpec, robot: Robot) -> EntropyRow:
    """Local entropy: S one-step actions at each of C configurations (Figs. 4.5, 4.6, 4.8a).

    Each configuration's end-effector samples get a fitted Gaussian; the row reports the
    mean over configurations with a 95 % t-interval, the realised RMS action norm after
    clipping, and the mean closed-form entropy of the linearised step
    ``x' ≈ f(q) + Δt J u`` (covariance ``Δt² J Σ_u Jᵀ``, no clipping).
    """
    configs = robot.sample_configurations(np.random.default_rng(spec.seed), spec.configs)
    noise_rng = np.random.default_rng([spec.seed, 1])
    jacobian = robot.jacobian(configs)
    noise = make_noise(spec, robot, jacobian)
    actions = np.clip(noise.sample(jacobian, noise_rng, spec.samples), -robot.action_limits, robot.action_limits)
    positions = robot.fk(robot.step(configs[:, None, :], actions))
    entropy, ci95 = mean_and_ci95(fitted_gaussian_entropy(positions))
    task_covariance = robot.control_dt**2 * jacobian @ noise.covariance(jacobian) @ jacobian.swapaxes(-1, -2)
    analytic = float(np.mean(gaussian_entropy_of_covariance(task_covariance)))
    return EntropyRow(spec.method, spec.power, spec.nsr, spec.scope, spec.norm, _rms(actions), entropy, ci95, analytic)


def measure_global(spec: EntropySpec, robot: Robot) -> EntropyRow:
    """Global entropy: ``samples`` random-policy trajectories of ``horizon`` steps from each
    of C starts (Fig. 4.8b), the noise re-drawn at the current configuration every step.

    For each start, the end-effector positions after every step of its trajectories are
    binned on a regular grid of about ``bins`` cells over the robot's workspace box and the
    Shannon entropy of the occupancy is taken (:func:`histogram_entropy`); the row reports
    the mean over starts with a 95 % t-interval. There is no closed form of it (``analytic`` None), except for
    colored noise: see :func:`episode_displacement_entropy`.
    """
    starts, positions, squared_norms = rollouts(spec, robot)
    per_start = positions.transpose(1, 0, 2, 3).reshape(spec.configs, -1, robot.m)
    low, high = robot.workspace_bounds()
    entropy, ci95 = mean_and_ci95(histogram_entropy(per_start, low, high, cast(int, spec.bins)))
    rms = float(np.sqrt(squared_norms.mean()))
    analytic = None
    if spec.method == "colored":
        jacobian = robot.jacobian(starts)
        noise = cast(ColoredActionNoise, make_noise(spec, robot, jacobian))
        analytic = float(np.mean(episode_displacement_entropy(noise, robot, jacobian)))
    return EntropyRow(spec.method, spec.power, spec.nsr, spec.scope, spec.norm, rms, entropy, ci95, analytic)


def rollouts(spec: EntropySpec, robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The random-policy rollouts of a global measurement (or of a ``colored`` spec of either scope).

    ``samples`` trajectories of ``horizon`` steps from each of C starts; the noise is re-drawn at the current
    configuration every step, except colored noise, whose episodes are drawn whole (one sequence per joint
    and trajectory) and stepped through; actions are clipped to the action limits.

    :return: ``(starts (C, n), positions (horizon, C, S, m) after every step, squared action norms
        (horizon, C, S) after clipping)``.
    """
    starts = robot.sample_configurations(np.random.default_rng(spec.seed), spec.configs)
    noise_rng = np.random.default_rng([spec.seed, 1])
    reference = robot.jacobian(starts)  # fixes σ_v under mean scaling
    horizon = cast(int, spec.horizon)  # (set for the global scope and colored noise)
    q = np.repeat(starts[:, None, :], spec.samples, axis=1)  # (C, S, n)
    episodes = None
    if spec.method == "colored":
        episodes = cast(ColoredActionNoise, make_noise(spec, robot, reference)).episodes(q.shape[:2], robot.n,
                                                                                          noise_rng)
    positions = np.empty((horizon, *q.shape[:2], robot.m))
    squared_norms = np.empty((horizon, *q.shape[:2]))
    for t in range(horizon):
        if episodes is not None:
            actions = episodes[:, :, t]
        else:
            jacobian = robot.jacobian(q)
            actions = make_noise(spec, robot, jacobian, reference).sample(jacobian, noise_rng, 1)[..., 0, :]
        actions = np.clip(actions, -robot.action_limits, robot.action_limits)
        squared_norms[t] = np.sum(actions**2, axis=-1)
        q = robot.step(q, actions)
        positions[t] = robot.fk(q)
    return starts, positions, squared_norms


def episode_displacement_entropy(noise: ColoredActionNoise, robot: Robot, jacobian: np.ndarray) -> np.ndarray:
    """Closed-form entropy of the linearised end-effector displacement over one episode of colored noise.

    Without clipping and to first order in the step, ``x_T − x_0 ≈ Δt J(q_0) Σ_t u_t`` with
    ``Σ_t u_t ~ N(0, σ² V_β(T) I_n)`` (:func:`~taskexp.exploration.colored.summed_variance`), so
    ``H = H(N(0, Δt² σ² V_β(T) J Jᵀ))``, nats; ``V_0(T) = T`` (white noise) and ``V_β(T)`` grows with β, so
    ``H`` grows with β by ``(m/2) log(V_β(T) / T)`` over white noise.

    :param jacobian: ``J(q_0)`` at the starts, ``(..., m, n)``.
    :return: one entropy per start, ``(...)``.
    """
    covariance = robot.control_dt**2 * jacobian @ noise.summed_covariance(robot.n) @ jacobian.swapaxes(-1, -2)
    return gaussian_entropy_of_covariance(covariance)


def measure(spec: EntropySpec, robot: Robot) -> EntropyRow:
    """Run the measurement ``spec`` describes on ``robot``.

    Degenerate samples give values that are not finite; they become ``None`` (:class:`EntropyRow`),
    so NumPy's warnings about them (``invalid value``, ``divide by zero``) are silenced here.
    """
    with np.errstate(all="ignore"):
        return measure_local(spec, robot) if spec.scope == "local" else measure_global(spec, robot)
