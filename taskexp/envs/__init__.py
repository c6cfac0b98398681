"""Environment registry: what every environment means to taskexp, and Gymnasium registration.

``register_envs`` runs when ``taskexp`` is imported; it only records entry-point strings,
so neither PyBullet nor torch is imported until an environment is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from taskexp.agents.hyperparameters import PPOHyperparameters
from taskexp.errors import TaskexpError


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
        the environment (no multi-trial vector environment; docs/batched.md).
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

#: The robot of the v1 TIAGo tasks: the right arm of a TIAGo++ (thesis §5.3, Tables A.9/A.11; docs/tiago.md).
TIAGO_V1_ROBOT = "tiago-dual-right"

ENVIRONMENTS: dict[str, EnvSpec] = {
    spec.name: spec
    for spec in [
        EnvSpec("planar-reach", "taskexp/PlanarReach-v0", "planar4", 300, 0.99, "taskexp.envs.planar:PlanarReachEnv",
                help="planar 4-link arm, goal disc (thesis Table A.7)", steps=500_000, observation="sincos",
                hyperparameters=PPOHyperparameters(),                                         # Table A.8
                vec_env=PLANAR_VEC_ENV, group_size=25),
        # v0: the single-arm TIAGo's frames with the thesis' limits (runs stored before v1 use these names).
        EnvSpec("tiago-reach", "taskexp/TiagoReach-v0", "tiago", 500, 0.99, "taskexp.envs.tiago.reach:TiagoReachEnv",
                help="v0: single-arm TIAGo frames reaching in PyBullet (Table A.9)", steps=1_000_000,
                hyperparameters=_REACH_PPO, vec_env=TIAGO_VEC_ENV, scene=True, group_size=10),
        EnvSpec("tiago-shelf", "taskexp/TiagoShelf-v0", "tiago", 500, 0.995, "taskexp.envs.tiago.shelf:TiagoShelfEnv",
                help="v0: single-arm TIAGo frames, 0.28 m shelf compartments (Table A.11)", steps=3_000_000,
                goal_observed=True, new_goal_each_episode=True, hyperparameters=_SHELF_PPO, vec_env=TIAGO_VEC_ENV,
                scene=True, robot_options=(("control_dt", 0.01),), group_size=4),
        # v1: the thesis' robot (TIAGo++ right arm) and, for the shelf, the scene of docs/tiago.md § "The shelf (v1)".
        EnvSpec("tiago-reach-v1", "taskexp/TiagoReach-v1", TIAGO_V1_ROBOT, 500, 0.99,
                "taskexp.envs.tiago.reach:TiagoReachEnv",
                help="TIAGo++ right arm reaching in PyBullet (Table A.9)", steps=1_000_000,
                hyperparameters=_REACH_PPO, vec_env=TIAGO_VEC_ENV, scene=True, group_size=10,
                task="tiago-reach", version=1, env_kwargs=(("version", 1),)),
        EnvSpec("tiago-shelf-v1", "taskexp/TiagoShelf-v1", TIAGO_V1_ROBOT, 500, 0.995,
                "taskexp.envs.tiago.shelf:TiagoShelfEnv",
                help="TIAGo++ right arm reaching into a shelf, new goal every episode (Table A.11)", steps=3_000_000,
                goal_observed=True, new_goal_each_episode=True, hyperparameters=_SHELF_PPO, vec_env=TIAGO_VEC_ENV,
                scene=True, robot_options=(("control_dt", 0.01),), group_size=4,
                task="tiago-shelf", version=1, env_kwargs=(("version", 1),)),
    ]
}


def batched_env_names() -> tuple[str, ...]:
    """Environments the batched trainer runs (those with a :attr:`EnvSpec.group_size`)."""
    return tuple(name for name, spec in ENVIRONMENTS.items() if spec.group_size is not None)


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
        raise TaskexpError(f"unknown env {name!r}; choose one of: {', '.join(ENVIRONMENTS)}") from None


def register_envs() -> None:
    """Register every environment with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for spec in ENVIRONMENTS.values():
        if spec.gym_id not in registry:
            register(id=spec.gym_id, entry_point=spec.entry_point, max_episode_steps=spec.horizon,
                     kwargs=spec.kwargs)
