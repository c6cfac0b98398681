"""Local and global task-space entropy measurement (thesis §4.6.1–4.6.2, Figs. 4.5–4.8).

A measurement is described by an :class:`EntropySpec` (what the results database hashes)
and produces one :class:`EntropyRow`. All configurations and samples are processed as
arrays; the only Python loop is over the time steps of the global rollout.

Random streams: the joint configurations come from ``default_rng(seed)`` and the noise
from ``default_rng([seed, 1])``, so every method measured with the same seed sees exactly
the same configurations.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.exploration.gaussian import fitted_gaussian_entropy, gaussian_entropy, histogram_entropy, mean_and_ci95
from taskexp.exploration.noise import ActionNoise, JointSpaceNoise, TaskSpaceNoise
from taskexp.robots import Robot

Method = Literal["joint", "jacobian", "taas"]
Scope = Literal["local", "global"]


@dataclass(frozen=True)
class EntropySpec:
    """One entropy measurement.

    :param env: environment name (its robot is measured).
    :param method: ``joint`` (isotropic joint noise), ``jacobian`` (method of power p on
        isotropic task noise) or ``taas`` (p = 0 with Null Space Reduction, eq. 4.5).
    :param power: p for ``jacobian`` (``taas`` uses p = 0), else ``None``.
    :param nsr: Null Space Reduction in percent for ``taas``, else ``None``.
    :param scope: ``local`` (one step from each configuration) or ``global`` (rollouts).
    :param norm: requested mean squared action norm ``E‖u‖²`` before clipping.
    :param configs: number of random joint configurations C.
    :param samples: actions per configuration S (local) or trajectories per start (global).
    :param seed: seed of configurations and noise.
    :param horizon: steps per trajectory (global only).
    :param bins: histogram cells over the workspace (global only).
    """

    env: str
    method: Method
    power: float | None
    nsr: float | None
    scope: Scope
    norm: float
    configs: int
    samples: int
    seed: int
    horizon: int | None = None
    bins: int | None = None

    def to_config(self) -> dict:
        return {"kind": "entropy", **asdict(self)}


@dataclass(frozen=True)
class EntropyRow:
    """Result of one measurement (the keys of ``taskexp entropy --json``)."""

    method: str
    power: float | None
    nsr: float | None
    scope: str
    norm: float
    rms_action_norm: float
    entropy: float
    ci95: float
    analytic: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def make_noise(spec: EntropySpec, robot: Robot, jacobian: np.ndarray) -> ActionNoise:
    """The noise model of ``spec`` at the given Jacobians, scaled to ``E‖u‖² = norm`` exactly."""
    if spec.method == "joint":
        return JointSpaceNoise.for_mean_squared_norm(spec.norm, robot.n)
    if spec.method == "jacobian":
        return TaskSpaceNoise.for_mean_squared_norm(jacobian, spec.power, spec.norm)
    if spec.method == "taas":
        std_old = np.sqrt(spec.norm / robot.n)  # E‖u‖² = n σ_old²
        return TaskSpaceNoise.null_space_reduction(robot.n, robot.m, std_old, spec.nsr)
    raise TaskexpError(f"unknown sampling method {spec.method!r}")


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
    analytic = float(np.mean(gaussian_entropy(task_covariance)))
    return EntropyRow(spec.method, spec.power, spec.nsr, spec.scope, spec.norm, _rms(actions), entropy, ci95, analytic)


def measure_global(spec: EntropySpec, robot: Robot) -> EntropyRow:
    """Global entropy: ``samples`` random-policy trajectories of ``horizon`` steps from each
    of C starts (Fig. 4.8b), the noise re-drawn at the current configuration every step.

    For each start, the end-effector positions after every step of its trajectories are
    binned on a regular grid of about ``bins`` cells over the robot's workspace box and the
    Shannon entropy of the occupancy is taken (:func:`histogram_entropy`); the row reports
    the mean over starts with a 95 % t-interval. There is no closed form (``analytic`` None).
    """
    starts = robot.sample_configurations(np.random.default_rng(spec.seed), spec.configs)
    noise_rng = np.random.default_rng([spec.seed, 1])
    q = np.repeat(starts[:, None, :], spec.samples, axis=1)  # (C, T, n)
    positions = np.empty((spec.horizon, *q.shape[:2], robot.m))
    squared_norms = np.empty((spec.horizon, *q.shape[:2]))
    for t in range(spec.horizon):
        jacobian = robot.jacobian(q)
        actions = make_noise(spec, robot, jacobian).sample(jacobian, noise_rng, 1)[..., 0, :]
        actions = np.clip(actions, -robot.action_limits, robot.action_limits)
        squared_norms[t] = np.sum(actions**2, axis=-1)
        q = robot.step(q, actions)
        positions[t] = robot.fk(q)
    per_start = positions.transpose(1, 0, 2, 3).reshape(spec.configs, -1, robot.m)
    low, high = robot.workspace_bounds()
    entropy, ci95 = mean_and_ci95(histogram_entropy(per_start, low, high, spec.bins))
    rms = float(np.sqrt(squared_norms.mean()))
    return EntropyRow(spec.method, spec.power, spec.nsr, spec.scope, spec.norm, rms, entropy, ci95, None)


def measure(spec: EntropySpec, robot: Robot) -> EntropyRow:
    """Run the measurement ``spec`` describes on ``robot``."""
    return measure_local(spec, robot) if spec.scope == "local" else measure_global(spec, robot)
