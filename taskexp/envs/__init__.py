"""Environment registry: what every environment means to taskexp, and Gymnasium registration.

``register_envs`` runs when ``taskexp`` is imported; it only records entry-point strings,
so neither PyBullet nor torch is imported until an environment is made.
"""

from __future__ import annotations

from dataclasses import dataclass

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
        ``f(num_envs, seed, episode_seed)``, or ``None`` (copies in a ``DummyVecEnv``).
    :param scene: whether the environment has a 3-D scene to render (``taskexp show``).
    :param robot_options: keyword arguments for :func:`taskexp.robots.load` that make the
        robot model match the environment (e.g. the shelf's 100 Hz control period).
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


ENVIRONMENTS: dict[str, EnvSpec] = {
    spec.name: spec
    for spec in [
        EnvSpec("planar-reach", "taskexp/PlanarReach-v0", "planar4", 300, 0.99, "taskexp.envs.planar:PlanarReachEnv",
                help="planar 4-link arm, goal disc (thesis Table A.7)", steps=500_000, observation="sincos",
                hyperparameters=PPOHyperparameters(),                                         # Table A.8
                vec_env="taskexp.agents.environments:planar_vec_env"),
        EnvSpec("tiago-reach", "taskexp/TiagoReach-v0", "tiago", 500, 0.99, "taskexp.envs.tiago.reach:TiagoReachEnv",
                help="TIAGo 7-DoF arm reaching in PyBullet (Table A.9)", steps=1_000_000,
                hyperparameters=PPOHyperparameters(batch_size=500),                           # Table A.10 (batch: ours)
                vec_env="taskexp.agents.environments:tiago_reach_vec_env", scene=True),
        EnvSpec("tiago-shelf", "taskexp/TiagoShelf-v0", "tiago", 500, 0.995, "taskexp.envs.tiago.shelf:TiagoShelfEnv",
                help="TIAGo reaching into a shelf, new goal every episode (Table A.11)", steps=3_000_000,
                goal_observed=True, new_goal_each_episode=True,
                hyperparameters=PPOHyperparameters(ent_coef=0.004, episodes_per_update=20, policy_hidden=256,
                                                   batch_size=1000),                          # Table A.12 (batch: ours)
                vec_env="taskexp.agents.environments:tiago_shelf_vec_env", scene=True,
                robot_options=(("control_dt", 0.01),)),
    ]
}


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
            register(id=spec.gym_id, entry_point=spec.entry_point, max_episode_steps=spec.horizon)
