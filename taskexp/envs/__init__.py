"""Environment catalogue: CLI names, robots, horizons and Gymnasium registration.

``register_envs`` runs when ``taskexp`` is imported; it only records entry-point strings,
so neither PyBullet nor torch is imported until an environment is made.
"""

from __future__ import annotations

from dataclasses import dataclass

from taskexp.errors import TaskexpError


@dataclass(frozen=True)
class EnvSpec:
    """What the CLI needs to know about an environment.

    :param name: CLI name (``--env``).
    :param gym_id: Gymnasium id.
    :param robot: robot registry name (:func:`taskexp.robots.load`).
    :param horizon: episode length in control steps.
    :param gamma: discount factor of the task.
    :param entry_point: ``module:Class`` of the single environment.
    :param robot_options: keyword arguments for :func:`taskexp.robots.load` that make the
        robot model match the environment (e.g. the shelf's 100 Hz control period).
    """

    name: str
    gym_id: str
    robot: str
    horizon: int
    gamma: float
    entry_point: str
    robot_options: tuple[tuple[str, float], ...] = ()


ENVIRONMENTS: dict[str, EnvSpec] = {
    spec.name: spec
    for spec in [
        EnvSpec("planar-reach", "taskexp/PlanarReach-v0", "planar4", 300, 0.99, "taskexp.envs.planar:PlanarReachEnv"),
        EnvSpec("tiago-reach", "taskexp/TiagoReach-v0", "tiago", 500, 0.99, "taskexp.envs.tiago.reach:TiagoReachEnv"),
        EnvSpec("tiago-shelf", "taskexp/TiagoShelf-v0", "tiago", 500, 0.995, "taskexp.envs.tiago.shelf:TiagoShelfEnv",
                (("control_dt", 0.01),)),
    ]
}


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
