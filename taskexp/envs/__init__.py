"""Environment registry: what every environment means to taskexp, and Gymnasium registration.

``register_envs`` runs when ``taskexp`` is imported; it only records entry-point strings,
so neither PyBullet nor torch is imported until an environment is made.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from taskexp.envs.physics import DEFAULT_PHYSICS, PHYSICS_ENGINES
from taskexp.errors import ConfigError, TaskexpError
from taskexp.hyperparameters import PPOHyperparameters

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.envs.goals import GoalRegion


@dataclass(frozen=True)
class EnvSpec:
    """Everything an environment means to the rest of taskexp (one entry per environment).

    :param name: CLI name (``--env``).
    :param gym_id: Gymnasium id.
    :param robot: robot registry name (:func:`taskexp.robots.load`).
    :param horizon: episode length in control steps.
    :param gamma: discount factor of the task.
    :param entry_point: ``module:Class`` of the single environment.
    :param help: one line for the CLI help.
    :param steps: the thesis' training length in environment steps (default of ``--steps``).
    :param observation: how joint angles are read from an observation: ``"sincos"``
        (``[sin q, cos q, ...]``) or ``"angles"`` (``[q, ...]``), see :func:`taskexp.taas.joint_angles`.
    :param goal_observed: whether the goal position follows the joint part of the observation.
    :param new_goal_each_episode: goal and start are drawn anew every episode (shelf); otherwise
        a seed is one trial (goal and start) for all episodes of a run (reaching tasks).
    :param hyperparameters: default PPO hyperparameters (thesis Tables A.8, A.10, A.12).
    :param vec_env: ``module:function`` of a natively vectorised SB3 ``VecEnv`` factory
        ``f(name, num_envs, seed, episode_seed)``, or ``None`` (copies in a ``DummyVecEnv``).
    :param scene: whether the environment has a 3-D scene to render (``taskexp show``).
    :param robot_options: keyword arguments for :func:`taskexp.robots.load` that make the
        robot model match the environment (e.g. the shelf's 100 Hz control period).
    :param task: the task family the environment is a version of (``tiago-shelf`` for
        ``tiago-shelf-v1``): the thesis' claims and tables of that task apply to every version.
        Default: ``name``.
    :param version: the Gymnasium version of the environment (the number after ``-v`` of
        :attr:`gym_id`); a change of behaviour is a new version, and runs of every version
        stay stored and reported under their own ``name``.
    :param env_kwargs: keyword arguments of :attr:`entry_point` that make this version (the
        robot model, the scene), passed by Gymnasium's registration and the vector environments.
    :param group_size: most agents per group of the batched trainer, or ``None`` if it cannot run
        the environment (no multi-trial vector environment; docs/batched.md). An environment with
        :attr:`robots`: the spec of each :func:`env_id` has its arm's (:data:`ARM_GROUP_SIZES`).
    :param physics: the physics engines the environment runs on (:data:`PHYSICS_ENGINES`), its default
        (:data:`DEFAULT_PHYSICS`) first; ``()`` where it has none (planar reaching: pure kinematics).
    :param robots: whether the environment takes a robot (``--robot``, :attr:`RunConfig.robot`; docs/arms.md):
        a run names it as :func:`env_id` ``reach[panda]``, whose spec :func:`get_env_spec` derives.
    :param goal_region: ``module:function`` of the region the goals are drawn from, ``f(spec)`` →
        :class:`~taskexp.envs.goals.GoalRegion` (TSB's bias initialisation, :func:`goal_region`), or ``None``
        where it is not known (then TSB cannot run the environment).
    """

    name: str
    gym_id: str
    robot: str
    horizon: int
    gamma: float
    entry_point: str
    help: str
    steps: int
    observation: str = "angles"
    goal_observed: bool = False
    new_goal_each_episode: bool = False
    hyperparameters: PPOHyperparameters = PPOHyperparameters()
    vec_env: str | None = None
    scene: bool = False
    robot_options: tuple[tuple[str, float], ...] = ()
    task: str = ""
    version: int = 0
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    group_size: int | None = None
    physics: tuple[str, ...] = ()
    robots: bool = False
    goal_region: str | None = None

    def __post_init__(self) -> None:
        if not self.task:
            object.__setattr__(self, "task", self.name)

    @property
    def kwargs(self) -> dict[str, Any]:
        """:attr:`env_kwargs` as a dict."""
        return dict(self.env_kwargs)


#: Hyperparameters of the TIAGo tasks: Table A.10 (reaching) and A.12 (shelf); the minibatch sizes are ours.
_REACH_PPO = PPOHyperparameters(batch_size=500)
_SHELF_PPO = PPOHyperparameters(ent_coef=0.004, episodes_per_update=20, policy_hidden=256, batch_size=1000)
PLANAR_VEC_ENV = "taskexp.agents.environments:planar_vec_env"
TIAGO_VEC_ENV = "taskexp.agents.environments:tiago_task_vec_env"
REACH_GOALS = "taskexp.envs.goals:tiago_reach_region"
SHELF_GOALS = "taskexp.envs.goals:tiago_shelf_region"

#: Physics engines of the TIAGo tasks (``--physics``; :mod:`taskexp.envs.physics`).
_TIAGO_PHYSICS = PHYSICS_ENGINES

#: Most agents per batched group of ``reach`` by arm (:attr:`EnvSpec.group_size` of its :func:`env_id`; docs/batched.md
#: § Groups and memory): a PyBullet copy of the arm holds (marginal resident memory, measured) Panda 87 MiB (its
#: collision meshes), KUKA iiwa 34 MiB, TIAGo 29 MiB; an agent holds its 10 training copies, so a group stays within
#: ~3.5 GiB as a TIAGo-reaching group of 10 (Panda 4 agents: 3.4 GiB; iiwa 9: 3.1 GiB; TIAGo 10: 2.9 GiB).
ARM_GROUP_SIZES = {"panda": 4, "kuka-iiwa": 9, "tiago": 10}
#: ... and for a URDF file (its worlds' memory is not known in advance): the smallest of the named arms'.
ARM_GROUP_SIZE = min(ARM_GROUP_SIZES.values())

#: The robot of the v1 TIAGo tasks: the right arm of a TIAGo++ (thesis §5.3, Tables A.9/A.11; docs/tiago.md).
TIAGO_V1_ROBOT = "tiago-dual-right"

ENVIRONMENTS: dict[str, EnvSpec] = {
    spec.name: spec
    for spec in [
        EnvSpec("planar-reach", "taskexp/PlanarReach-v0", "planar4", 300, 0.99, "taskexp.envs.planar:PlanarReachEnv",
                help="planar 4-link arm, goal disc (thesis Table A.7)", steps=500_000, observation="sincos",
                hyperparameters=PPOHyperparameters(),                                         # Table A.8
                vec_env=PLANAR_VEC_ENV, group_size=25, goal_region="taskexp.envs.goals:planar_region"),
        # v0: the single-arm TIAGo's frames with the thesis' limits (runs stored before v1 use these names).
        EnvSpec("tiago-reach", "taskexp/TiagoReach-v0", "tiago", 500, 0.99, "taskexp.envs.tiago.reach:TiagoReachEnv",
                help="v0: single-arm TIAGo frames reaching in PyBullet (Table A.9)", steps=1_000_000,
                hyperparameters=_REACH_PPO, vec_env=TIAGO_VEC_ENV, scene=True, group_size=10,
                physics=_TIAGO_PHYSICS, goal_region=REACH_GOALS),
        EnvSpec("tiago-shelf", "taskexp/TiagoShelf-v0", "tiago", 500, 0.995, "taskexp.envs.tiago.shelf:TiagoShelfEnv",
                help="v0: single-arm TIAGo frames, 0.28 m shelf compartments (Table A.11)", steps=3_000_000,
                goal_observed=True, new_goal_each_episode=True, hyperparameters=_SHELF_PPO, vec_env=TIAGO_VEC_ENV,
                scene=True, robot_options=(("control_dt", 0.01),), group_size=4, physics=_TIAGO_PHYSICS,
                goal_region=SHELF_GOALS),
        # v1: the thesis' robot (TIAGo++ right arm) and, for the shelf, the scene of docs/tiago.md § "The shelf (v1)".
        EnvSpec("tiago-reach-v1", "taskexp/TiagoReach-v1", TIAGO_V1_ROBOT, 500, 0.99,
                "taskexp.envs.tiago.reach:TiagoReachEnv",
                help="TIAGo++ right arm reaching in PyBullet (Table A.9)", steps=1_000_000,
                hyperparameters=_REACH_PPO, vec_env=TIAGO_VEC_ENV, scene=True, group_size=10,
                task="tiago-reach", version=1, env_kwargs=(("version", 1),), physics=_TIAGO_PHYSICS,
                goal_region=REACH_GOALS),
        EnvSpec("tiago-shelf-v1", "taskexp/TiagoShelf-v1", TIAGO_V1_ROBOT, 500, 0.995,
                "taskexp.envs.tiago.shelf:TiagoShelfEnv",
                help="TIAGo++ right arm reaching into a shelf, new goal every episode (Table A.11)", steps=3_000_000,
                goal_observed=True, new_goal_each_episode=True, hyperparameters=_SHELF_PPO, vec_env=TIAGO_VEC_ENV,
                scene=True, robot_options=(("control_dt", 0.01),), group_size=4,
                task="tiago-shelf", version=1, env_kwargs=(("version", 1),), physics=_TIAGO_PHYSICS,
                goal_region=SHELF_GOALS),
        # Any serial arm (issue 20, docs/arms.md): --robot panda|kuka-iiwa|tiago|PATH.urdf.
        EnvSpec("reach", "taskexp/ArmReach-v0", "", 500, 0.99, "taskexp.envs.tiago.arm:ArmReachEnv",
                help="any serial arm reaching (--robot panda, kuka-iiwa, tiago or a URDF; Table A.9's recipe)",
                steps=1_000_000, hyperparameters=_REACH_PPO, vec_env=TIAGO_VEC_ENV, scene=True,
                group_size=ARM_GROUP_SIZE, physics=_TIAGO_PHYSICS, robots=True,
                goal_region="taskexp.envs.goals:arm_reach_region"),
    ]
}

#: ``--robot`` names of :func:`env_id` (paths to ``.urdf`` files are accepted too).
ROBOT_HELP = "panda, kuka-iiwa, tiago (robot v1, the TIAGo++ right arm) or a path to a .urdf file"


def robot_env_names() -> list[str]:
    """Environments that take ``--robot``."""
    return [name for name, spec in ENVIRONMENTS.items() if spec.robots]


def env_id(env: str, robot: str | None = None, ee_link: str | None = None) -> str:
    """The name of ``env`` on ``robot`` (``reach[panda]``, ``reach[/abs/arm.urdf|tool0]``), checked: ``env``
    must take a robot exactly when one is given, and the robot must exist and parse (one-line errors). A
    robot is its canonical name or the URDF's absolute path (:func:`taskexp.robots.profile.canonical_robot`).
    ``env`` may itself be an id (``reach[panda]``, then without ``robot``): it is checked and made canonical."""
    base, named, named_link = split_env_id(env)
    if named is not None:
        if robot is not None or (ee_link is not None and named_link is not None):
            raise TaskexpError(f"env {env} names its robot already; give it once (--env reach --robot ...)")
        env, robot, ee_link = base, named, named_link if ee_link is None else ee_link
    spec = get_env_spec(env)
    if robot is None:
        if ee_link is not None:
            raise TaskexpError("--ee-link needs --robot")
        if spec.robots:
            raise TaskexpError(f"env {env} needs --robot ({ROBOT_HELP})")
        return env
    if not spec.robots:
        raise TaskexpError(f"env {env} takes no --robot (its robot is fixed); --robot applies to: "
                           f"{', '.join(robot_env_names())}")
    from taskexp.robots.profile import arm_profile, canonical_robot

    robot = canonical_robot(robot)
    arm_profile(robot, ee_link)  # parses and checks the URDF
    return f"{env}[{robot}{'' if ee_link is None else '|' + ee_link}]"


def split_env_id(name: str) -> tuple[str, str | None, str | None]:
    """``(env, robot, ee_link)`` of an :func:`env_id`."""
    if not name.endswith("]") or "[" not in name:
        return name, None, None
    env, _, rest = name[:-1].partition("[")
    robot, _, ee_link = rest.partition("|")
    return env, robot, ee_link or None


_ROBOT_SPECS: dict[str, EnvSpec] = {}


def _robot_spec(name: str) -> EnvSpec:
    """The spec of an :func:`env_id` with a robot: the environment's with the robot's constructor
    keywords (the robot checked by :func:`~taskexp.robots.profile.arm_profile`) and the batched trainer's
    group size for the arm (:data:`ARM_GROUP_SIZES`; a URDF file: :data:`ARM_GROUP_SIZE`); both engines run it."""
    if name not in _ROBOT_SPECS:
        from dataclasses import replace

        env, robot, ee_link = split_env_id(name)
        base = get_env_spec(env)
        if not base.robots or not robot:
            raise TaskexpError(f"unknown env {name!r}; choose one of: {', '.join(ENVIRONMENTS)}")
        from taskexp.robots.profile import arm_profile

        arm_profile(robot, ee_link)  # a one-line error for a bad robot, its URDF or its end-effector link
        kwargs = (*base.env_kwargs, ("robot", robot), ("ee_link", ee_link))
        # A Gymnasium id of its own (gymnasium.make(spec.gym_id) builds this arm's env: pictures, DummyVecEnv).
        import hashlib

        from gymnasium.envs.registration import register, registry

        stem, _, version = base.gym_id.rpartition("-v")
        label = robot if "/" not in robot and robot.isascii() and ee_link is None else \
            "urdf" + hashlib.sha256(name.encode()).hexdigest()[:12]
        gym_id = f"{stem}-{label}-v{version}"
        if gym_id not in registry:
            register(id=gym_id, entry_point=base.entry_point, max_episode_steps=base.horizon, kwargs=dict(kwargs))
        group_size = None if base.group_size is None else ARM_GROUP_SIZES.get(robot, base.group_size)
        _ROBOT_SPECS[name] = replace(base, name=name, gym_id=gym_id, robot=robot, task=base.task, env_kwargs=kwargs,
                                     group_size=group_size)
    return _ROBOT_SPECS[name]


def batched_env_names() -> tuple[str, ...]:
    """Environments the batched trainer runs (those with a :attr:`EnvSpec.group_size`)."""
    return tuple(name for name, spec in ENVIRONMENTS.items() if spec.group_size is not None)


def goal_region_tasks() -> list[str]:
    """The tasks (:attr:`EnvSpec.task`) whose goal region is known (:attr:`EnvSpec.goal_region`), in registry
    order."""
    return list(dict.fromkeys(spec.task for spec in ENVIRONMENTS.values() if spec.goal_region is not None))


def goal_region(env: str) -> GoalRegion:
    """The goal region of environment ``env`` (:attr:`EnvSpec.goal_region`; one-line error for environments
    without one).

    :param env: an environment name or :func:`env_id`.
    """
    spec = get_env_spec(env)
    if spec.goal_region is None:
        raise TaskexpError(f"no goal region known for env {env!r} (TSB runs on the tasks: "
                           f"{', '.join(goal_region_tasks())})")
    module, _, function = spec.goal_region.partition(":")
    region: GoalRegion = getattr(importlib.import_module(module), function)(spec)
    return region


def env_names() -> list[str]:
    """Registered environment names, in registry order."""
    return list(ENVIRONMENTS)


def env_help() -> str:
    """``name (help); ...`` of every environment, for CLI help texts."""
    return "; ".join(f"{spec.name} ({spec.help})" for spec in ENVIRONMENTS.values())


def get_env_spec(name: str) -> EnvSpec:
    """Look up an environment by CLI name; one-line error for unknown names."""
    try:
        return ENVIRONMENTS[name]
    except KeyError:
        if name.endswith("]") and "[" in name:
            return _robot_spec(name)
        raise TaskexpError(f"unknown env {name!r}; choose one of: {', '.join(ENVIRONMENTS)}") from None


def check_physics(env: str, physics: str | None) -> str | None:
    """``physics`` as a run stores it: ``None`` for the default engine (:data:`DEFAULT_PHYSICS`, also when
    named), else the engine's name; a :class:`TaskexpError` unless ``env`` runs on it."""
    if physics is None:
        return None
    if physics not in PHYSICS_ENGINES:
        raise ConfigError("physics", f"must be one of {', '.join(PHYSICS_ENGINES)}, got {physics!r}")
    spec = get_env_spec(env)
    if physics not in spec.physics:
        engines = f"runs only on {', '.join(spec.physics)}" if spec.physics else \
            "has no physics engine (kinematics only)"
        users = ", ".join(name for name, other in ENVIRONMENTS.items() if physics in other.physics)
        raise TaskexpError(f"{env} {engines}; --physics {physics} applies to: {users}")
    return None if physics == DEFAULT_PHYSICS else physics


def register_envs() -> None:
    """Register every environment with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for spec in ENVIRONMENTS.values():
        if spec.gym_id not in registry:
            register(id=spec.gym_id, entry_point=spec.entry_point, max_episode_steps=spec.horizon,
                     kwargs=spec.kwargs)
