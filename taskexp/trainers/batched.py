"""The batched trainer: S independent PPO agents in one network with a leading agent axis (issue 11).

A planar run costs little arithmetic (a 64-unit network on a 4-joint arm); what costs is the
per-operation overhead of Python and torch, which one-run-per-process pays once per seed.
Here every tensor carries a leading axis of S agents (PureJaxRL's many-seeds idea; the layout
follows CleanRL's ``ppo_continuous_action.py``), so the overhead is paid once for the group.
Environments: planar reaching and both TIAGo tasks (:data:`GROUP_ENVS`; issue 9), whatever the
task's observation (``sincos`` or ``angles``, with the goal where the task observes it) and
hyperparameters (network widths, episodes per update, minibatch size, entropy coefficient).

**Algorithm** (PPO, Schulman et al. 2017, with exactly the semantics of our Stable-Baselines3
runs, :mod:`taskexp.trainers.sb3`; thesis Tables A.8, A.10, A.12). Per update:

1. *Rollout*: the S × E copies of one natively vectorised environment step in lock-step for
   one horizon T (E = ``episodes_per_update``): agent s acts in its E copies, which are exactly
   the copies :func:`taskexp.agents.environments.make_vec_env` builds for agent s's seed (the
   run's trial in reaching; in the shelf copy i seeded ``seed + i``, a new goal every episode).
   Actions ``u ~ π_θs(·|o)`` are sent clipped to the action box;
   their (unclipped) log-probabilities and the values ``V(o)`` are stored.
   *Time-limit bootstrapping*: a truncated step's reward gets ``+ γ V(o_terminal)`` (SB3).
2. *GAE* (:func:`returns_and_advantages`): SB3's ``RolloutBuffer.compute_returns_and_advantage``
   on ``(T, S, E)`` arrays.
3. *Update* (:func:`ppo_update`): ``n_epochs`` passes over shuffled minibatches of
   ``batch_size`` samples; the loss of agent s is SB3's ``L = L_clip + c_ent·L_ent + c_vf·L_vf``
   with advantages normalised over agent s's minibatch (and the entropy averaged over it), its
   gradient clipped to norm ``max_grad_norm`` over agent s's parameters, then one Adam step
   (SB3's ``eps = 1e-5``). Summing the S losses before ``backward`` gives every agent exactly its
   own gradient.

**Per agent**, as with one SB3 run per seed: the parameters (networks of Table A.8, weights and
biases uniform in ±``init_uniform``, action-net bias 0, log-std parameterisation), the trial,
the initialisation, noise and minibatch streams (one ``torch.Generator`` each, derived from the
seed), the advantage normalisation, the gradient clipping and the evaluation stream
(seed + :data:`~taskexp.trainers.EVAL_SEED_OFFSET`, plus the step count for curve points).
Shared: the environment object, the tensors and one Adam over the stacked parameters (Adam is
element-wise, so it is one Adam per agent). A seed's result therefore does not depend on which
seeds share its group (tested). Evaluations (:meth:`BatchedPPO.evaluation_env`): where a run
keeps one trial (reaching) on the training copies themselves, restarted afterwards; where goals
change every episode (shelf) on copies of their own, seeded as the SB3 trainer's.

**Methods**: ``ppo`` (SB3's diagonal Gaussian, ``torch.distributions.Normal``) and ``taas``
(:class:`~taskexp.taas.distribution.TaskSpaceGaussian`, Jacobian at ``q + Δt·μ`` without
gradient, as :meth:`TAASPolicy.jacobian_at_mean`; the kinematics and eSVD of
:func:`task_kinematics`: closed forms for the planar arm; for TIAGo a batch-last chain Jacobian,
LAPACK in rollouts and a Jacobi eSVD in updates; all the same distribution as LAPACK's).

**Groups** (:func:`plan_groups`): runs share a group when everything but seed, Std and NSR is
equal and their parameters have the same shapes: TAAS runs at 100 % NSR (no null-space
standard deviation) form groups of their own. Std and NSR only set each agent's initial log
standard deviations. Group size: at most :attr:`EnvSpec.group_size` agents (planar 25: one core
saturates at about that size; TIAGo: capped by the PyBullet worlds' memory, ``docs/batched.md``).
"""

from __future__ import annotations

import ctypes
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from itertools import pairwise
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch

from taskexp.agents.config import RunConfig
from taskexp.agents.evaluation import SUCCESS_RETURN, Evaluation
from taskexp.agents.hyperparameters import PPOHyperparameters
from taskexp.envs import PLANAR_VEC_ENV, TIAGO_VEC_ENV, get_env_spec
from taskexp.errors import TaskexpError
from taskexp.trainers import EVAL_SEED_OFFSET, ProgressFn, ResultRows, curve_row

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.taas.policy import ObservationKind

#: Most agents per group unless :attr:`EnvSpec.group_size` says otherwise: planar throughput saturates one
#: core at about S = 25 (docs/batched.md).
GROUP_SIZE = 25

# Most agents per group by environment: :attr:`EnvSpec.group_size` (docs/batched.md). A TIAGo copy is a
# PyBullet world of ~29 MiB (:data:`PYBULLET_WORLD_MIB`); an agent holds its E training copies (reach 10,
# shelf 20) and, for the shelf, 10 evaluation copies: about 0.29 / 0.86 GiB per agent, so a group stays
# within ~3.5 GiB (reach 10 agents: 2.8 GiB; shelf 4: 3.4 GiB). Throughput hardly grows beyond
# that (the PyBullet steps dominate).

#: Resident memory of one PyBullet world (a DIRECT client alone takes 28 MiB; measured, docs/batched.md).
PYBULLET_WORLD_MIB = 29

#: SB3's PPO defaults our runs use (``vf_coef``; Adam's ``eps`` from ``ActorCriticPolicy``).
VALUE_COEFFICIENT = 0.5
ADAM_EPS = 1e-5

#: Independent random streams of an agent, derived from its seed with ``numpy.random.SeedSequence``.
STREAMS = {"init": 0, "noise": 1, "minibatch": 2}

#: Config fields that may differ inside a group (they set only an agent's trial and initial stds).
PER_AGENT_FIELDS = ("seed", "std", "nsr")

#: glibc ``mallopt`` parameters (malloc.h) and the values the batched trainer runs with.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 * 2**20  # glibc's maximum
TRIM_THRESHOLD = 2**31 - 1  # mallopt takes an int: ~2 GiB


# ------------------------------------------------------------------------------------------
# Groups
# ------------------------------------------------------------------------------------------


def group_key(config: dict) -> str | None:
    """What runs of one group share: the stored configuration without seed, Std and NSR, plus
    whether TAAS has a null-space standard deviation (NSR < 100 %); ``None`` for a job the
    batched trainer does not run (another trainer or kind)."""
    if config.get("kind") != "train" or config.get("trainer") != "batched":
        return None
    shared = {name: value for name, value in config.items() if name not in PER_AGENT_FIELDS}
    shared["null_std"] = config.get("nsr") is not None and config["nsr"] < 100
    return json.dumps(shared, sort_keys=True)


def plan_groups(todo: Sequence[tuple[int, dict]], workers: int = 2,
                max_size: int | None = None) -> list[list[tuple[int, dict]]]:
    """Split pending jobs ``(job id, stored config)`` into groups the batched trainer runs together.

    Jobs of one :func:`group_key` are cut, in their order, into as few groups of at most
    ``max_size`` (default: the environment's :attr:`EnvSpec.group_size`) as possible, of nearly equal
    size; when that makes fewer groups than a multiple of ``workers``, the largest groups are
    split further (while they have more than one job), so all workers stay busy to the end. Jobs
    the batched trainer does not run come back as groups of one. Groups are returned largest
    first (longest first: the sweep's tail stays short).

    :param workers: worker processes that run groups side by side.
    :param max_size: most jobs per group, for every environment.
    """
    if workers < 1 or (max_size is not None and max_size < 1):
        raise TaskexpError(f"plan_groups needs workers >= 1 and max_size >= 1, got {workers}, {max_size}")
    by_key: dict[str, list[tuple[int, dict]]] = {}
    singles: list[list[tuple[int, dict]]] = []
    for job in todo:
        key = group_key(job[1])
        if key is None:
            singles.append([job])
        else:
            by_key.setdefault(key, []).append(job)
    counts = {key: math.ceil(len(jobs) / (max_size or group_size(jobs[0][1]["env"]))) for key, jobs in by_key.items()}
    jobs_total = sum(len(jobs) for jobs in by_key.values())
    target = min(jobs_total, math.ceil(sum(counts.values()) / workers) * workers)
    while sum(counts.values()) < target:
        key = max((k for k in counts if counts[k] < len(by_key[k])), key=lambda k: len(by_key[k]) / counts[k])
        counts[key] += 1
    groups = [chunk for key, jobs in by_key.items() for chunk in _even_chunks(jobs, counts[key])]
    return sorted(groups + singles, key=len, reverse=True)


def group_size(env: str) -> int:
    """Most agents per group for ``env`` (its :attr:`EnvSpec.group_size`, else :data:`GROUP_SIZE`)."""
    return get_env_spec(env).group_size or GROUP_SIZE


def _even_chunks(items: list, count: int) -> list[list]:
    """``items`` in order, cut into ``count`` consecutive chunks whose sizes differ by at most one."""
    size, extra = divmod(len(items), count)
    bounds = np.cumsum([0, *(size + (i < extra) for i in range(count))])
    return [items[bounds[i]:bounds[i + 1]] for i in range(count)]


def _option(value: float | None) -> float:
    """A method option the method always resolves (TAAS: ``nsr``, ``power``)."""
    assert value is not None, "option not resolved by the method"
    return float(value)


def check_group(configs: Sequence[RunConfig]) -> None:
    """Raise :class:`TaskexpError` unless ``configs`` can train as one group."""
    if not configs:
        raise TaskexpError("a batched group needs at least one run")
    keys = {group_key(config.to_config()) for config in configs}
    if None in keys:
        raise TaskexpError("the batched trainer runs only configurations with trainer 'batched'")
    if len(keys) > 1:
        raise TaskexpError("runs of one batched group must agree in everything but seed, std and nsr "
                           "(and have a null-space std all or none)")
    if get_group_env(configs[0].env) is None:
        raise TaskexpError(f"the batched trainer has no multi-trial vector environment for {configs[0].env}")


# ------------------------------------------------------------------------------------------
# Process set-up
# ------------------------------------------------------------------------------------------


def tune_malloc() -> bool:
    """Keep freed memory in the process (glibc): ``M_MMAP_THRESHOLD`` = 32 MiB, ``M_TRIM_THRESHOLD`` ≈ 2 GiB.

    The update's temporaries are 0.1–2 MB. With glibc's defaults they are ``mmap``-ed and
    returned to the system on every free, and faulted in again (≈ 10⁵ minor page faults per
    update at S = 25); the environment variables ``MALLOC_MMAP_THRESHOLD_`` /
    ``MALLOC_TRIM_THRESHOLD_`` do the same before a process starts. Applies to allocations
    from now on; returns ``False`` where there is no glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    mmap_set = bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
    return mmap_set and bool(libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def agent_generator(seed: int, stream: str) -> torch.Generator:
    """Agent ``seed``'s random stream ``stream`` (:data:`STREAMS`), independent of every other agent's."""
    state = np.random.SeedSequence([seed, STREAMS[stream]]).generate_state(2, np.uint32)
    return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))


# ------------------------------------------------------------------------------------------
# Environments: S agents × E copies in one vector environment
# ------------------------------------------------------------------------------------------


def _planar_group_env(env: str, seeds: Sequence[int], copies: int, episode_seeds: Sequence[int | None] | None = None,
                      physics: str | None = None):
    """``len(seeds) × copies`` planar copies; agent i's copies face the trial of ``seeds[i]``,
    taken from :func:`~taskexp.agents.environments.make_vec_env` for that seed (``episode_seeds``:
    unused, planar reaching keeps one trial; ``physics``: none, planar reaching is kinematics only)."""
    from taskexp.agents.environments import make_vec_env
    from taskexp.envs import check_physics

    check_physics(env, physics)
    from taskexp.envs.planar_vec import PlanarReachVecEnv

    class QuietPlanarReachVecEnv(PlanarReachVecEnv):
        """Step infos with only what PPO reads (``TimeLimit.truncated``, ``terminal_observation``):
        the full per-copy info dicts are two thirds of a step's time at 250 copies."""

        def _info_dicts(self, configurations, goals, ee_positions, distances, truncated=None):
            if truncated is None:
                return [{} for _ in range(len(configurations))]
            return [{"TimeLimit.truncated": done} for done in truncated.tolist()]

    group = QuietPlanarReachVecEnv(len(seeds) * copies, seed=0)
    group.reset()
    for agent, seed in enumerate(seeds):
        trial = make_vec_env(env, 1, seed=seed)
        trial.reset()
        rows = range(agent * copies, (agent + 1) * copies)
        group.set_attr("goal", trial.get_attr("goal")[0], rows)
        group.set_attr("q0", trial.get_attr("q0")[0], rows)
    group.reset()  # every copy restarts its (new) trial
    return group


def _tiago_group_env(env: str, seeds: Sequence[int], copies: int, episode_seeds: Sequence[int | None] | None = None,
                     physics: str | None = None):
    """``len(seeds) × copies`` TIAGo copies in one :class:`~taskexp.envs.tiago.vec.TiagoVecEnv`; agent i's
    copies are those of ``make_vec_env(env, copies, seeds[i], episode_seeds[i], physics)``
    (:func:`~taskexp.agents.environments.make_group_vec_env`)."""
    from taskexp.agents.environments import make_group_vec_env

    return make_group_vec_env(env, seeds, copies, episode_seeds, physics)


#: Multi-trial vector environments by :attr:`EnvSpec.vec_env`, ``f(env, seeds, copies_per_seed, episode_seeds=None,
#: physics=None)``:
#: agent i's copies seeded as ``make_vec_env(env, copies_per_seed, seeds[i], episode_seeds[i])``.
GROUP_BUILDERS: dict[str, Callable] = {PLANAR_VEC_ENV: _planar_group_env, TIAGO_VEC_ENV: _tiago_group_env}


def get_group_env(name: str, physics: str | None = None) -> Callable | None:
    """The multi-trial vector environment ``f(seeds, copies_per_seed, episode_seeds=None)`` of environment
    ``name`` on ``physics`` (:attr:`RunConfig.physics`), or ``None`` where the batched trainer cannot run it
    (no :attr:`EnvSpec.group_size`)."""
    spec = get_env_spec(name)
    builder = GROUP_BUILDERS.get(spec.vec_env or "")
    return None if builder is None or spec.group_size is None else partial(builder, name, physics=physics)


# ------------------------------------------------------------------------------------------
# The agents: stacked networks and action distributions
# ------------------------------------------------------------------------------------------


class StackedMLP:
    """S multilayer perceptrons with a leading agent axis: ReLU hidden layers, linear output.

    Layer ``i`` maps ``x (S, B, in)`` to ``x @ W_i + b_i`` with ``W_i (S, in, out)``, ``b_i (S, 1, out)``.
    """

    def __init__(self, sizes: Sequence[int], agents: int):
        self.layers = [(torch.zeros(agents, fan_in, fan_out, requires_grad=True),
                        torch.zeros(agents, 1, fan_out, requires_grad=True))
                       for fan_in, fan_out in pairwise(sizes)]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        for index, (weight, bias) in enumerate(self.layers):
            x = torch.baddbmm(bias, x, weight)
            if index < len(self.layers) - 1:
                x = torch.relu(x)
        return x

    def parameters(self) -> list[torch.Tensor]:
        return [tensor for layer in self.layers for tensor in layer]


class GaussianHead:
    """``ppo``: SB3's state-independent diagonal Gaussian ``N(μ, diag(σ²))``, one learnable
    ``log σ`` per joint and agent, initialised to ``log Std`` (thesis §3.1.4)."""

    def __init__(self, configs: Sequence[RunConfig], robot):
        stds = torch.tensor([config.std for config in configs]).log()
        self.log_std = stds.view(-1, 1, 1).repeat(1, 1, robot.n).requires_grad_()
        self.noise_dim = robot.n

    def parameters(self) -> list[torch.Tensor]:
        return [self.log_std]

    def features(self, obs: torch.Tensor) -> np.ndarray | None:
        """What the distribution needs from an observation besides μ: nothing."""
        return None

    def distribution(self, features: np.ndarray | None, mean: torch.Tensor,
                     update: bool = False) -> torch.distributions.Normal:
        return torch.distributions.Normal(mean, self.log_std.exp(), validate_args=False)

    def sample(self, distribution: torch.distributions.Normal, noise: torch.Tensor) -> torch.Tensor:
        """``u = μ + σ ε`` for standard-normal ``ε``."""
        return distribution.loc + distribution.scale * noise

    @staticmethod
    def log_prob(distribution, actions: torch.Tensor) -> torch.Tensor:
        return distribution.log_prob(actions).sum(-1)

    @staticmethod
    def entropy(distribution) -> torch.Tensor:
        return distribution.entropy().sum(-1)

    def sb3_parameters(self) -> dict[str, torch.Tensor]:
        """SB3 state-dict name → tensor ``(S, ...)`` of this head's parameters."""
        return {"log_std": self.log_std[:, 0, :]}


def _lapack_esvd(jacobian: torch.Tensor, singular_floor: float, dtype: torch.dtype | None = None):
    """:func:`~taskexp.kinematics.jacobian_methods.esvd` (LAPACK) with the results in ``dtype``."""
    from taskexp.kinematics.jacobian_methods import esvd

    return tuple(x if dtype is None else x.to(dtype) for x in esvd(jacobian, singular_floor))


def task_kinematics(robot) -> tuple[Callable, Callable, Callable]:
    """``(J, rollout eSVD, update eSVD)`` of a robot for TAAS: its Jacobian on float64 torch tensors
    ``(..., n) → (..., m, n)`` and two eSVDs with the contract of
    :func:`~taskexp.kinematics.jacobian_methods.esvd` (plus ``dtype`` of the results).

    * planar task space (``m = 2``): the robot's own closed-form Jacobian and the closed-form
      :func:`~taskexp.kinematics.two_row_svd.two_row_esvd` everywhere;
    * a URDF chain (TIAGo, ``m = 3``): :class:`~taskexp.kinematics.batch_last.ChainJacobian`, LAPACK for a
      rollout step's few hundred Jacobians (faster there: the Jacobi eSVD's ~400 kernels cost a fixed
      ~3 ms) and :func:`~taskexp.kinematics.batch_last.jacobi_esvd` for an update's thousands (2–3× faster
      than LAPACK there). Both are the same distribution (densities and entropies agree to rounding;
      tested), so the choice depends only on the phase, never on the group.
    """
    from taskexp.kinematics.batch_last import ChainJacobian, jacobi_esvd
    from taskexp.kinematics.two_row_svd import two_row_esvd
    from taskexp.robots.urdf import UrdfRobot

    if robot.m == 2:
        return robot.jacobian, two_row_esvd, two_row_esvd
    jacobian = ChainJacobian(robot.chain) if isinstance(robot, UrdfRobot) else robot.jacobian
    return jacobian, _lapack_esvd, jacobi_esvd


class TaskSpaceHead:
    """``taas``: :class:`~taskexp.taas.distribution.TaskSpaceGaussian` (thesis §4.5) with one
    learnable ``log σ_v`` per task axis and one ``log σ₀`` per agent (absent at 100 % NSR),
    initialised from Std and NSR with eq. 4.5; the Jacobian is taken at ``q + Δt μ`` without
    gradient (:meth:`~taskexp.taas.policy.TAASPolicy.jacobian_at_mean`)."""

    def __init__(self, configs: Sequence[RunConfig], robot, observation: str):
        from taskexp.exploration.noise import nsr_standard_deviations

        stds = [nsr_standard_deviations(robot.n, robot.m, config.std, _option(config.nsr)) for config in configs]
        self.robot, self.observation, self.power = robot, observation, _option(configs[0].power)
        self.task_log_std = torch.tensor([task for task, _ in stds]).log().view(-1, 1, 1).repeat(1, 1, robot.m)
        self.task_log_std.requires_grad_()
        self.null_log_std = None if stds[0][1] == 0 else torch.tensor([null for _, null in stds]).log().view(-1, 1)
        if self.null_log_std is not None:
            self.null_log_std.requires_grad_()
        self.null_dim = robot.n - min(robot.m, robot.n) if self.null_log_std is not None else 0
        self.noise_dim = robot.m + self.null_dim
        self.jacobian, self.rollout_esvd, self.update_esvd = task_kinematics(robot)

    def parameters(self) -> list[torch.Tensor]:
        return [self.task_log_std] + ([self.null_log_std] if self.null_log_std is not None else [])

    def features(self, obs: torch.Tensor) -> np.ndarray | None:
        """The joint angles ``q`` (float64) decoded from observations, as :meth:`TAASPolicy.jacobian_at_mean`
        decodes them (computed once per rollout step and once per update, not per minibatch)."""
        from taskexp.taas.policy import joint_angles

        kind = cast("ObservationKind", self.observation)
        return joint_angles(obs.detach(), self.robot.n, kind).double().numpy()

    def jacobian_at_mean(self, q: np.ndarray, mean: torch.Tensor) -> torch.Tensor:
        """``J(q + Δt μ)`` in float64, without gradient (as :meth:`TAASPolicy.jacobian_at_mean`;
        the Jacobian itself evaluated on torch tensors, :func:`task_kinematics`)."""
        return self.jacobian(torch.from_numpy(self.robot.step(q, mean.detach().double().numpy())))

    def distribution(self, q: np.ndarray | None, mean: torch.Tensor, update: bool = False):
        """The TAAS distribution around ``mean``.

        :param update: for a PPO update's minibatch (thousands of Jacobians at once) rather than
            a rollout step; only chooses how the eSVD is computed (:func:`task_kinematics`).
        """
        from taskexp.taas.distribution import TaskSpaceGaussian

        assert q is not None, "TAAS needs the joint angles (features)"

        null_std = None if self.null_log_std is None else self.null_log_std.exp()
        decomposition = self.update_esvd if update else self.rollout_esvd
        return TaskSpaceGaussian(mean, self.jacobian_at_mean(q, mean), self.task_log_std.exp(), null_std,
                                 self.power, decomposition=partial(decomposition, dtype=mean.dtype))

    def sample(self, distribution, noise: torch.Tensor) -> torch.Tensor:
        """``u = μ + J_p† σ_v ε_v + V R σ₀ ε₀`` for standard-normal ``ε = (ε_v, ε₀)``."""
        m = self.robot.m
        return distribution.transform(noise[..., :m], noise[..., m:] if self.null_dim else None)

    @staticmethod
    def log_prob(distribution, actions: torch.Tensor) -> torch.Tensor:
        return distribution.log_prob(actions)

    @staticmethod
    def entropy(distribution) -> torch.Tensor:
        return distribution.entropy()

    def sb3_parameters(self) -> dict[str, torch.Tensor]:
        names = {"task_log_std": self.task_log_std[:, 0, :]}
        if self.null_log_std is not None:
            names["null_log_std"] = self.null_log_std[:, 0]
        return names


def _head(configs: Sequence[RunConfig], robot, observation: str) -> GaussianHead | TaskSpaceHead:
    """The action distribution the group's method declares (:attr:`~taskexp.methods.base.Method.batched_head`)."""
    from taskexp.methods import get_method

    head = get_method(configs[0].method).batched_head
    if head == "gaussian":
        return GaussianHead(configs, robot)
    if head == "task-space":
        return TaskSpaceHead(configs, robot, observation)
    raise TaskexpError(f"the batched trainer has no action distribution for method {configs[0].method}")


class BatchedPolicy:
    """S actor-critics (thesis Table A.8): policy network → mean action μ, value network → V,
    the method's action distribution around μ; all parameters with a leading agent axis.

    Initialisation (Table A.8, :class:`~taskexp.taas.policy.UniformInitPolicy`): every weight and
    bias uniform in ``[−init_uniform, init_uniform]``, drawn from the agent's own ``init`` stream
    in SB3's module order (policy hidden layers, value hidden layers, action net, value net;
    weight ``(out, in)`` then bias), then the action-net bias set to 0.
    """

    def __init__(self, configs: Sequence[RunConfig], robot, observation: str, obs_dim: int):
        hp = configs[0].hyperparameters
        agents = len(configs)
        self.policy_net = StackedMLP([obs_dim] + [hp.policy_hidden] * hp.hidden_layers + [robot.n], agents)
        self.value_net = StackedMLP([obs_dim] + [hp.value_hidden] * hp.hidden_layers + [1], agents)
        self.head = _head(configs, robot, observation)
        self._initialise([config.seed for config in configs], hp.init_uniform)

    @torch.no_grad()
    def _initialise(self, seeds: Sequence[int], bound: float) -> None:
        policy, value = self.policy_net.layers, self.value_net.layers
        linears = policy[:-1] + value[:-1] + [policy[-1], value[-1]]  # SB3's module order
        for agent, seed in enumerate(seeds):
            generator = agent_generator(seed, "init")
            for weight, bias in linears:
                fan_in, fan_out = weight.shape[1:]
                weight[agent] = torch.empty(fan_out, fan_in).uniform_(-bound, bound, generator=generator).T
                bias[agent, 0] = torch.empty(fan_out).uniform_(-bound, bound, generator=generator)
        policy[-1][1].zero_()

    def parameters(self) -> list[torch.Tensor]:
        return self.policy_net.parameters() + self.value_net.parameters() + self.head.parameters()

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean actions ``(S, B, n)`` and values ``(S, B)`` of observations ``(S, B, obs_dim)``."""
        return self.policy_net(obs), self.value_net(obs).squeeze(-1)

    def values(self, obs: torch.Tensor) -> torch.Tensor:
        return self.value_net(obs).squeeze(-1)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor, features, entropy: bool):
        """Values, log-probabilities and (if asked) entropies, each ``(S, B)`` (SB3's ``evaluate_actions``).

        :param features: ``head.features(obs)``.
        """
        mean, values = self.forward(obs)
        distribution = self.head.distribution(features, mean, update=True)
        return (values, self.head.log_prob(distribution, actions),
                self.head.entropy(distribution) if entropy else None)

    # SB3 interchange: agent ``index`` as an SB3 policy state dict (UniformInitPolicy / TAASPolicy names).
    def _sb3_names(self) -> dict[str, torch.Tensor]:
        names: dict[str, torch.Tensor] = {}
        for prefix, layers, output in (("policy_net", self.policy_net.layers, "action_net"),
                                       ("value_net", self.value_net.layers, "value_net")):
            for i, (weight, bias) in enumerate(layers):
                name = f"mlp_extractor.{prefix}.{2 * i}" if i < len(layers) - 1 else output
                names[f"{name}.weight"], names[f"{name}.bias"] = weight.transpose(1, 2), bias[:, 0]
        return {**names, **self.head.sb3_parameters()}

    def sb3_state_dict(self, index: int) -> dict[str, torch.Tensor]:
        """Agent ``index``'s parameters under the names of its SB3 policy's ``state_dict()``."""
        return {name: tensor[index].detach().clone() for name, tensor in self._sb3_names().items()}

    @torch.no_grad()
    def load_sb3_state_dict(self, index: int, state: dict[str, torch.Tensor]) -> None:
        """Set agent ``index``'s parameters from an SB3 policy's ``state_dict()`` (same names)."""
        for name, tensor in self._sb3_names().items():
            tensor[index] = state[name]


# ------------------------------------------------------------------------------------------
# PPO: rollout, GAE, update
# ------------------------------------------------------------------------------------------


@dataclass
class Rollout:
    """One rollout of S agents × E copies × T steps, time-major ``(T, S, E, ...)``."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor  # with time-limit bootstrapping
    episode_starts: torch.Tensor
    env_rewards: np.ndarray  # (T, S, E) as the environment gave them (training-episode curve)
    last_values: torch.Tensor  # (S, E): V of the observation after the last step
    last_dones: torch.Tensor  # (S, E)


@dataclass
class Batch:
    """Flattened training data of S agents, ``(S, N, ...)`` in SB3's order (copy-major: i = e·T + t).

    ``features``: the head's per-sample inputs (TAAS: joint angles, a float64 array), or ``None``.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    old_log_probs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    features: np.ndarray | None = None

    @classmethod
    def from_rollout(cls, rollout: Rollout, advantages: torch.Tensor, returns: torch.Tensor,
                     head: GaussianHead | TaskSpaceHead) -> Batch:
        def flat(x: torch.Tensor) -> torch.Tensor:  # (T, S, E, ...) -> (S, E·T, ...)
            x = x.movedim(0, 2)
            return x.reshape(x.shape[0], x.shape[1] * x.shape[2], *x.shape[3:]).contiguous()

        obs = flat(rollout.obs)
        return cls(obs, flat(rollout.actions), flat(rollout.log_probs), flat(advantages), flat(returns),
                   head.features(obs))

    def gather(self, order: torch.Tensor) -> Batch:
        """Each agent's samples in its own order ``order (S, N)``."""
        def take(x: torch.Tensor) -> torch.Tensor:
            index = order.view(*order.shape, *([1] * (x.ndim - 2))).expand(*order.shape, *x.shape[2:])
            return x.gather(1, index)

        features = None if self.features is None else \
            np.take_along_axis(self.features, order.numpy()[..., None], axis=1)
        return Batch(take(self.obs), take(self.actions), take(self.old_log_probs), take(self.advantages),
                     take(self.returns), features)

    def slice(self, start: int, stop: int) -> Batch:
        return Batch(self.obs[:, start:stop], self.actions[:, start:stop], self.old_log_probs[:, start:stop],
                     self.advantages[:, start:stop], self.returns[:, start:stop],
                     None if self.features is None else self.features[:, start:stop])


def returns_and_advantages(rewards: torch.Tensor, values: torch.Tensor, episode_starts: torch.Tensor,
                           last_values: torch.Tensor, last_dones: torch.Tensor, gamma: float,
                           gae_lambda: float) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE(λ) advantages and TD(λ) returns (SB3's ``RolloutBuffer.compute_returns_and_advantage``).

    ``δ_t = r_t + γ V_{t+1} (1 − d_{t+1}) − V_t``, ``A_t = δ_t + γ λ (1 − d_{t+1}) A_{t+1}``,
    ``R_t = A_t + V_t``, where ``d_{t+1}`` is the episode start of step t + 1 (the last step
    uses ``last_dones`` and ``last_values``). Arrays are time-major ``(T, ...)``.

    :return: ``(advantages, returns)``.
    """
    advantages = torch.zeros_like(rewards)
    last_advantage = torch.zeros_like(last_values)
    for t in reversed(range(rewards.shape[0])):
        if t == rewards.shape[0] - 1:
            next_non_terminal, next_values = 1.0 - last_dones, last_values
        else:
            next_non_terminal, next_values = 1.0 - episode_starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_values * next_non_terminal - values[t]
        last_advantage = delta + gamma * gae_lambda * next_non_terminal * last_advantage
        advantages[t] = last_advantage
    return advantages, advantages + values


def clip_grad_norms_(parameters: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale each agent's gradient to norm at most ``max_norm`` (``torch.nn.utils.clip_grad_norm_``
    per agent: factor ``min(1, max_norm / (‖g_s‖ + 1e-6))``); returns the norms ``(S,)``."""
    grads = [p.grad for p in parameters if p.grad is not None]
    norms = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0).sqrt()
    factor = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(factor.view(-1, *([1] * (g.ndim - 1))))
    return norms


def ppo_update(policy: BatchedPolicy, optimizer: torch.optim.Optimizer, batch: Batch, hp: PPOHyperparameters,
               permutation: Callable[[], torch.Tensor], stats: dict[str, list] | None = None) -> None:
    """SB3's ``PPO.train()`` for S agents at once (no value clipping, no target KL: our settings).

    :param permutation: returns each agent's minibatch order for the next epoch, ``(S, N)``.
    :param stats: if given, filled with what SB3's ``PPO.train`` logs, per minibatch and agent
        (:func:`update_statistics` reduces it); the update itself is the same.
    """
    samples = batch.advantages.shape[1]
    parameters = policy.parameters()
    for _ in range(hp.n_epochs):
        shuffled = batch.gather(permutation())  # every field gathered once per epoch
        for start in range(0, samples, hp.batch_size):
            minibatch = shuffled.slice(start, start + hp.batch_size)
            values, log_prob, entropy = policy.evaluate_actions(minibatch.obs, minibatch.actions, minibatch.features,
                                                                entropy=hp.ent_coef != 0 or stats is not None)
            advantages = minibatch.advantages
            if advantages.shape[1] > 1:  # per agent and minibatch (SB3: normalize_advantage)
                advantages = (advantages - advantages.mean(1, keepdim=True)) / (advantages.std(1, keepdim=True) + 1e-8)
            ratio = torch.exp(log_prob - minibatch.old_log_probs)
            clipped = torch.clamp(ratio, 1 - hp.clip_range, 1 + hp.clip_range)
            policy_loss = -torch.min(advantages * ratio, advantages * clipped).mean(1)
            value_loss = (minibatch.returns - values).pow(2).mean(1)
            loss = policy_loss + VALUE_COEFFICIENT * value_loss
            if hp.ent_coef != 0:
                assert entropy is not None
                loss = loss + hp.ent_coef * -entropy.mean(1)
            if stats is not None:
                _record_minibatch(stats, ratio, log_prob - minibatch.old_log_probs, policy_loss, value_loss, entropy,
                                  loss, hp.clip_range)
            optimizer.zero_grad(set_to_none=False)
            loss.sum().backward()  # agent s's parameters get exactly ∂L_s/∂θ_s
            clip_grad_norms_(parameters, hp.max_grad_norm)
            optimizer.step()


def make_optimizer(parameters: list[torch.Tensor], learning_rate: float) -> torch.optim.Optimizer:
    """One Adam over the stacked parameters (element-wise: one Adam per agent), SB3's ``eps``."""
    for parameter in parameters:
        parameter.grad = torch.zeros_like(parameter)
    try:
        return torch.optim.Adam(parameters, lr=learning_rate, eps=ADAM_EPS, fused=True)
    except (RuntimeError, TypeError):  # pragma: no cover - builds without fused CPU Adam
        return torch.optim.Adam(parameters, lr=learning_rate, eps=ADAM_EPS)


# ------------------------------------------------------------------------------------------
# The group
# ------------------------------------------------------------------------------------------


class BatchedPPO:
    """S PPO agents of one group: their policy, optimizer, training environment and streams.

    :param configs: the runs (:func:`check_group` must accept them).
    """

    def __init__(self, configs: Sequence[RunConfig]):
        check_group(configs)
        torch.set_num_threads(1)  # one core per group; the sweep runs groups side by side
        self.configs = list(configs)
        first = configs[0]
        self.hp = first.hyperparameters
        self.agents, self.copies, self.horizon, self.gamma = len(configs), self.hp.episodes_per_update, \
            first.horizon, first.gamma
        self.seeds = [config.seed for config in configs]
        make_env = get_group_env(first.env, first.physics)  # check_group: the group shares its physics
        assert make_env is not None  # check_group
        self._make_env = make_env
        self.env = self._make_env(self.seeds, self.copies)
        self.robot = self.env.get_attr("robot")[0]
        self.low, self.high = self.env.action_space.low, self.env.action_space.high
        self.obs_dim = self.env.observation_space.shape[0]
        spec = get_env_spec(first.env)
        self.policy = BatchedPolicy(configs, self.robot, spec.observation, self.obs_dim)
        self.optimizer = make_optimizer(self.policy.parameters(), self.hp.learning_rate)
        self.noise_streams = [agent_generator(seed, "noise") for seed in self.seeds]
        self.minibatch_streams = [agent_generator(seed, "minibatch") for seed in self.seeds]
        #: Whether evaluations see episodes of their own (shelf: new goals from the evaluation seeds)
        #: rather than the run's trial, which the training copies face already.
        self.own_evaluation_episodes = spec.new_goal_each_episode
        self.eval_envs: dict[int, Any] = {}  # evaluation environments by copies per agent (own episodes only)
        self.obs = self._tensor(self.env.reset(), self.copies)
        self.episode_starts = torch.ones(self.agents, self.copies)

    def _tensor(self, obs: np.ndarray, copies: int) -> torch.Tensor:
        return torch.from_numpy(obs).view(self.agents, copies, -1)

    def _noise(self, streams: Sequence[torch.Generator], copies: int) -> torch.Tensor:
        """Standard-normal draws ``(T, S, copies, d)`` for one horizon, agent s from ``streams[s]``."""
        shape = (self.horizon, copies, self.policy.head.noise_dim)
        return torch.stack([torch.randn(shape, generator=stream) for stream in streams], 1)

    def _sample(self, obs: torch.Tensor, mean: torch.Tensor, noise: torch.Tensor):
        """Actions of the policy's distribution around ``mean`` for standard-normal ``noise``, and the distribution."""
        head = self.policy.head
        distribution = head.distribution(head.features(obs), mean)
        return head.sample(distribution, noise), distribution

    def _clip(self, actions: torch.Tensor) -> np.ndarray:
        """Actions as sent to the environment: clipped to the action box (SB3), ``(S·copies, n)``."""
        return np.clip(actions.reshape(-1, actions.shape[-1]).numpy(), self.low, self.high)

    @torch.no_grad()
    def collect_rollout(self) -> Rollout:
        """One horizon of every copy (SB3's ``collect_rollouts`` with ``n_steps`` = horizon)."""
        T, S, E = self.horizon, self.agents, self.copies
        noise = self._noise(self.noise_streams, E)
        obs_buffer = torch.zeros(T, S, E, self.obs_dim)
        actions = torch.zeros(T, S, E, self.robot.n)
        log_probs, values, rewards, episode_starts = (torch.zeros(T, S, E) for _ in range(4))
        env_rewards = np.zeros((T, S, E), dtype=np.float32)
        for t in range(T):
            mean, value = self.policy.forward(self.obs)
            action, distribution = self._sample(self.obs, mean, noise[t])
            log_prob = self.policy.head.log_prob(distribution, action)
            next_obs, reward, dones, infos = self.env.step(self._clip(action))
            reward_t = torch.from_numpy(reward).view(S, E)
            env_rewards[t] = reward.reshape(S, E)
            done_t = torch.from_numpy(dones).view(S, E)
            if dones.any():  # time-limit bootstrapping: r += γ V(terminal observation)
                terminal = next_obs.copy()
                for index in np.flatnonzero(dones):
                    if infos[index].get("TimeLimit.truncated", False):
                        terminal[index] = infos[index]["terminal_observation"]
                truncated = torch.tensor([info.get("TimeLimit.truncated", False) for info in infos]).view(S, E)
                terminal_values = self.policy.values(self._tensor(terminal, E))
                reward_t = torch.where(done_t & truncated, reward_t + self.gamma * terminal_values, reward_t)
            obs_buffer[t], actions[t], log_probs[t], values[t] = self.obs, action, log_prob, value
            rewards[t], episode_starts[t] = reward_t, self.episode_starts
            self.obs = self._tensor(next_obs, E)
            self.episode_starts = done_t.float()
        if not bool(self.episode_starts.all()):
            raise TaskexpError("training-episode curve needs rollouts of exactly one episode per copy")
        return Rollout(obs_buffer, actions, log_probs, values, rewards, episode_starts, env_rewards,
                       self.policy.values(self.obs), self.episode_starts)

    def train(self, rollout: Rollout, statistics: bool = False) -> list[dict[str, float]] | None:
        """GAE, then the PPO update of every agent; ``statistics``: return each agent's ``train/*`` scalars
        (:func:`update_statistics`, for ``--tensorboard``; the update is the same)."""
        advantages, returns = returns_and_advantages(rollout.rewards, rollout.values, rollout.episode_starts,
                                                     rollout.last_values, rollout.last_dones, self.gamma,
                                                     self.hp.gae_lambda)
        batch = Batch.from_rollout(rollout, advantages, returns, self.policy.head)
        samples = batch.advantages.shape[1]
        stats: dict[str, list] | None = {} if statistics else None
        ppo_update(self.policy, self.optimizer, batch, self.hp,
                   lambda: torch.stack([torch.randperm(samples, generator=g) for g in self.minibatch_streams]), stats)
        if stats is None:
            return None
        return update_statistics(stats, -(-samples // self.hp.batch_size), rollout.values, returns, self.policy.head)

    def evaluation_env(self, copies: int):
        """The environment of an evaluation with ``copies`` copies per agent (``copies ≤ E``), and its copies per agent.

        As the SB3 trainer's curve and evaluation environments,
        ``make_vec_env(env, copies, seed, episode_seed=seed + EVAL_SEED_OFFSET)`` per agent. Where a
        run keeps one trial (reaching), those copies face exactly the trial the training copies face,
        so the training environment itself serves (its first ``copies`` copies per agent count;
        :meth:`evaluate` restarts it afterwards, which puts every copy back where the rollout left it:
        at the start of its trial). Where every episode draws a new goal (shelf), the copies are
        built once per copy count and continue their episode streams from one evaluation to the
        next, as the SB3 trainer's curve environment does; :meth:`restart_evaluations` discards them.
        """
        if not self.own_evaluation_episodes:
            return self.env, self.copies
        if copies not in self.eval_envs:
            self.eval_envs[copies] = self._make_env(self.seeds, copies,
                                                    [seed + EVAL_SEED_OFFSET for seed in self.seeds])
        return self.eval_envs[copies], copies

    def restart_evaluations(self) -> None:
        """Close the evaluation environments: the next evaluation gets fresh copies (as the SB3 trainer
        builds its final evaluation environment after training; a PyBullet copy holds ~29 MiB)."""
        for env in self.eval_envs.values():
            env.close()
        self.eval_envs.clear()

    @torch.no_grad()
    def evaluate(self, episodes: int, deterministic: bool, seeds: Sequence[int]) -> list[Evaluation]:
        """Every agent's :func:`taskexp.agents.evaluation.evaluate_policy`, all at once.

        ``min(episodes, E)`` copies per agent (:meth:`evaluation_env`) run ``ceil(episodes / copies)``
        rounds of one horizon; stochastic actions are drawn from the agent's stream
        ``seeds[s]``. Metrics as there (extra copies of the last round count for the action norm only).
        """
        copies = min(episodes, self.copies)
        env, env_copies = self.evaluation_env(copies)
        if env is self.env and not bool(self.episode_starts.all()):
            raise TaskexpError("an evaluation on the training copies needs them at the start of their episodes")
        streams = [torch.Generator().manual_seed(seed) for seed in seeds]
        rounds = -(-episodes // copies)
        returns = np.zeros((rounds, self.agents, copies))
        discounted = np.zeros((rounds, self.agents, copies))
        squared_norms = np.zeros((self.agents, copies))
        sent = np.zeros((self.agents, env_copies, self.robot.n), dtype=np.float32)  # other copies stand still
        for round_ in range(rounds):
            obs = self._tensor(env.reset(), env_copies)[:, :copies]
            noise = None if deterministic else self._noise(streams, copies)
            for t in range(self.horizon):
                mean = self.policy.policy_net(obs)
                actions = self._clip(mean if noise is None else self._sample(obs, mean, noise[t])[0])
                sent[:, :copies] = actions.reshape(self.agents, copies, -1)
                next_obs, rewards, _, _ = env.step(sent.reshape(-1, self.robot.n))
                obs = self._tensor(next_obs, env_copies)[:, :copies]
                rewards = rewards.reshape(self.agents, env_copies)[:, :copies]
                returns[round_] += rewards
                discounted[round_] += self.gamma**t * rewards
                squared_norms += np.sum(actions.astype(float) ** 2, axis=-1).reshape(self.agents, copies)
        if env is self.env:  # back to where the rollout left the training copies
            self.obs = self._tensor(env.reset(), self.copies)
        returns = returns.transpose(1, 0, 2).reshape(self.agents, -1)[:, :episodes]
        discounted = discounted.transpose(1, 0, 2).reshape(self.agents, -1)[:, :episodes]
        rms = np.sqrt(squared_norms.mean(-1) / (rounds * self.horizon))
        return [Evaluation(mode="deterministic" if deterministic else "stochastic", episodes=episodes,
                           mean_return=float(returns[s].mean()), performance=float(discounted[s].mean()),
                           success=bool(returns[s].mean() >= SUCCESS_RETURN), rms_action_norm=float(rms[s]))
                for s in range(self.agents)]

    def close(self) -> None:
        self.restart_evaluations()
        self.env.close()


def train_group(configs: Sequence[RunConfig], progress: ProgressFn | None = None,
                save_policy: bool = False, tensorboard: str | None = None) -> list[ResultRows]:
    """Train the runs ``configs`` as one batched group and evaluate them.

    The schedule is the SB3 trainer's (:func:`taskexp.trainers.sb3.train`): ``ceil(steps / (E·T))``
    updates; a periodic evaluation before training and after every ``curve_every``-th rollout
    (before that rollout's update, as SB3's callback sees it); the final stochastic and
    deterministic evaluations from the seed stream ``seed + EVAL_SEED_OFFSET``.

    :param progress: called with the environment steps every run of the group has done, after every rollout.
    :param save_policy: add to each run's rows a last ``policy`` row carrying its agent's SB3-named state dict
        (``batched-state-dict``, :mod:`taskexp.agents.policies`; stored by the coordinating process).
    :param tensorboard: write each run's TensorBoard event log below this directory (one ``SummaryWriter`` per
        agent, SB3's scalar names: :mod:`taskexp.trainers.tensorboard`; the same rows with or without it).
    :return: one list of result rows per config, in order: two ``eval`` rows, ``curve``,
        ``train_curve`` and ``summary`` (``trainer: "batched"``, ``group_size``; ``wall_s`` is the group's).
    """
    tune_malloc()
    group = BatchedPPO(configs)
    first = configs[0]
    steps_per_update = group.copies * group.horizon
    updates = -(-first.steps // steps_per_update)
    curves: list[list[dict]] = [[] for _ in configs]
    train_curves: list[list[dict]] = [[] for _ in configs]
    discount = first.gamma ** np.arange(group.horizon)
    from taskexp.trainers import tensorboard as tb

    logs = tb.EventLogs(tensorboard, configs)

    def curve_point(steps: int) -> None:
        seeds = [config.seed + EVAL_SEED_OFFSET + steps for config in configs]
        for curve, result in zip(curves, group.evaluate(first.curve_episodes, False, seeds), strict=True):
            curve.append({"step": steps, **result.to_dict()})
        logs.write(steps, [tb.eval_scalars(curve[-1], group.horizon) for curve in curves])

    started = time.perf_counter()
    curve_point(0)
    for update in range(1, updates + 1):
        rollout = group.collect_rollout()
        episode_returns = rollout.env_rewards.astype(float).sum(0).mean(-1)  # (S,)
        episode_performance = np.einsum("t,tse->se", discount, rollout.env_rewards.astype(float)).mean(-1)
        for s, curve in enumerate(train_curves):
            curve.append({"step": (update - 1) * steps_per_update, "mean_return": float(episode_returns[s]),
                          "performance": float(episode_performance[s])})
        logs.write(update * steps_per_update, [tb.rollout_scalars(curve[-1]["mean_return"], curve[-1]["performance"],
                                                                  group.horizon) for curve in train_curves])
        if update % first.curve_every == 0:
            curve_point(update * steps_per_update)
        if progress:
            progress(update * steps_per_update)
        logs.write(update * steps_per_update, group.train(rollout, statistics=bool(logs)))
    wall = time.perf_counter() - started
    steps = updates * steps_per_update
    seeds = [config.seed + EVAL_SEED_OFFSET for config in configs]
    group.restart_evaluations()
    evaluations = [group.evaluate(first.eval_episodes, deterministic, seeds) for deterministic in (False, True)]
    group.close()
    logs.close()
    if save_policy:
        from taskexp.agents.policies import batched_artifact

        policies = [[("policy", batched_artifact(group.policy.sb3_state_dict(s), config))]
                    for s, config in enumerate(configs)]
    return [[("eval", evaluations[0][s].to_dict()), ("eval", evaluations[1][s].to_dict()),
             ("curve", curve_row(curves[s], episodes=first.curve_episodes)),
             ("train_curve", curve_row(train_curves[s], episodes=group.copies)),
             ("summary", {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "trainer": "batched",
                          "group_size": len(configs)}), *(policies[s] if save_policy else [])]
            for s in range(len(configs))]


@torch.no_grad()
def _record_minibatch(stats: dict[str, list], ratio: torch.Tensor, log_ratio: torch.Tensor, policy_loss: torch.Tensor,
                      value_loss: torch.Tensor, entropy: torch.Tensor | None, loss: torch.Tensor,
                      clip_range: float) -> None:
    """One minibatch's SB3 ``PPO.train`` statistics, each ``(S,)``, appended to ``stats`` (``epoch_kl``: this
    epoch's approximate KL divergences, restarted by :func:`update_statistics` at every epoch's first minibatch)."""
    stats.setdefault("policy_gradient_loss", []).append(policy_loss.detach().numpy().copy())
    stats.setdefault("value_loss", []).append(value_loss.detach().numpy().copy())
    assert entropy is not None  # asked for whenever statistics are
    stats.setdefault("entropy_loss", []).append((-entropy.detach().mean(1)).numpy().copy())
    stats.setdefault("clip_fraction", []).append(((ratio - 1).abs() > clip_range).float().mean(1).numpy().copy())
    stats.setdefault("approx_kl", []).append(((torch.exp(log_ratio) - 1) - log_ratio).mean(1).numpy().copy())
    stats["loss"] = [loss.detach().numpy().copy()]


def update_statistics(stats: dict[str, list], minibatches_per_epoch: int, values: torch.Tensor,
                      returns: torch.Tensor, head: GaussianHead | TaskSpaceHead) -> list[dict[str, float]]:
    """Per agent, the ``train/*`` scalars of one update as SB3's ``PPO.train`` logs them: means over every
    minibatch (``approx_kl``: over the last epoch's), the last minibatch's ``loss``, the explained variance of
    the rollout's values ``(T, S, E)`` for its ``returns``, and ``std`` for a Gaussian head (SB3's ``log_std``)."""
    means = {name: np.mean(np.stack(stats[name]), 0) for name in
             ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction")}
    means["approx_kl"] = np.mean(np.stack(stats["approx_kl"][-minibatches_per_epoch:]), 0)
    means["loss"] = stats["loss"][-1]
    flat_values = values.movedim(1, 0).reshape(values.shape[1], -1).double()
    flat_returns = returns.movedim(1, 0).reshape(returns.shape[1], -1).double()
    variance = flat_returns.var(1, unbiased=False)
    explained = 1 - (flat_returns - flat_values).var(1, unbiased=False) / variance
    means["explained_variance"] = torch.where(variance == 0, torch.nan, explained).numpy()
    if isinstance(head, GaussianHead):
        means["std"] = head.log_std.detach().exp().mean((1, 2)).numpy()
    return [{f"train/{name}": float(value[s]) for name, value in means.items()} for s in range(values.shape[1])]
