"""Pictures of a TIAGo scene (thesis Figs. 4.4b and 5.1), rendered headless.

PyBullet's TinyRenderer (``getCameraImage(renderer=ER_TINY_RENDERER)``) needs no display.
The goal ball is drawn as a red visual-only sphere; with ``steps > 0`` a policy runs first
and the end-effector path is drawn as a chain of small visual-only spheres (TinyRenderer does
not draw debug lines), from green (start) to blue. Visual-only bodies have no collision
shape, so they do not change the dynamics. :func:`scene_picture` also returns the camera, so
that world points can be drawn into the picture (TSB's initial bias distributions, Fig. 5.7).
``taskexp show`` is the command-line front end.
"""

from __future__ import annotations

import warnings

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from taskexp.errors import TaskexpError

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.envs.tiago.sim import Camera

#: ``act(observation, action_space) -> action``.
Policy = Callable[[np.ndarray, spaces.Box], np.ndarray]

#: Standard deviation (rad/s) of the untrained Gaussian policy of :func:`random_policy`
#: (the thesis' initial standard deviation, Tables A.8 and A.12).
RANDOM_POLICY_STD = 1.0

#: At most this many spheres are drawn along a trace (evenly spaced along the steps).
MAX_TRACE_SPHERES = 200


def random_policy(seed: int, std: float = RANDOM_POLICY_STD) -> Policy:
    """An untrained Gaussian policy: ``N(0, std²)`` per joint, clipped to the action box."""
    rng = np.random.default_rng([seed, 2])

    def act(observation: np.ndarray, space: spaces.Box) -> np.ndarray:
        return np.clip(std * rng.standard_normal(space.shape), space.low, space.high).astype(np.float32)

    return act


def saved_policy(path: str | Path) -> Policy:
    """The deterministic (mean) action of a saved Stable-Baselines3 PPO model (``.zip``)."""
    path = Path(path)
    if not path.is_file():
        raise TaskexpError(f"policy {path} does not exist (give 'random' or a saved model file)")
    try:
        from stable_baselines3 import PPO

        model = PPO.load(str(path), device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a foreign or damaged file
        raise TaskexpError(f"cannot load a Stable-Baselines3 PPO model from {path}: {exc}".splitlines()[0]) from None

    def act(observation: np.ndarray, space: spaces.Box) -> np.ndarray:
        action, _ = model.predict(observation, deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(space.shape)

    return act


def scene_picture(gym_id: str, seed: int, width: int, height: int, steps: int = 0, policy: Policy | None = None,
                  show_goal: bool = True, physics: str | None = None) -> tuple[np.ndarray, Camera, np.ndarray]:
    """Reset ``gym_id`` with ``seed``, run ``steps`` steps of ``policy`` (drawing the
    end-effector trace) and render the scene, with the camera it was rendered from (to draw
    world points into the picture, e.g. TSB's initial bias distributions, thesis Fig. 5.7:
    :func:`taskexp.reporting.ch5_figures.project_points`).

    :param policy: the policy of the trace (default: :func:`random_policy` of ``seed``).
    :param show_goal: draw the episode's goal ball.
    :param physics: the physics engine of the trace (``None``: the environment's default, PyBullet);
        the picture is drawn by PyBullet either way.
    :return: RGB image ``(height, width, 3)``, ``uint8``, the camera ``(eye, target, field of view)`` and
        the end-effector positions of the trace ``(steps + 1, 3)`` (the start alone without steps).
    """
    import gymnasium as gym

    from taskexp.envs.tiago.base import TiagoEnv

    act = policy if policy is not None else random_policy(seed)
    kwargs: dict[str, Any] = {} if physics is None else {"physics": physics}
    with warnings.catch_warnings():  # "TiagoShelf-v0 is out of date": v0 pictures of stored runs are deliberate
        warnings.filterwarnings("ignore", message=".*is out of date.*", category=DeprecationWarning)
        env = gym.make(gym_id, **kwargs)
    scene = env.unwrapped
    if not isinstance(scene, TiagoEnv) or not isinstance(env.action_space, spaces.Box):
        env.close()
        raise TaskexpError(f"{gym_id} is not a TIAGo scene")
    try:
        observation, info = env.reset(seed=seed)
        positions = [info["ee_position"]]
        for _ in range(steps):
            observation, _, terminated, truncated, info = env.step(act(observation, env.action_space))
            positions.append(info["ee_position"])
            if terminated or truncated:
                break
        trace = np.array(positions, dtype=float)
        if steps:
            scene.sim.draw_trace(trace, MAX_TRACE_SPHERES)
        return scene.render_image(width, height, show_goal=show_goal), scene.camera, trace
    finally:
        env.close()
