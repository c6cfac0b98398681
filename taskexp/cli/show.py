"""``taskexp show``: a picture of a TIAGo scene (thesis Figs. 4.4b and 5.1), rendered headless.

PyBullet's TinyRenderer (``getCameraImage(renderer=ER_TINY_RENDERER)``) needs no display.
The goal ball is drawn as a red visual-only sphere; ``--trace`` runs a policy for
``--steps`` control steps first and draws the end-effector path as a chain of small
visual-only spheres (TinyRenderer does not draw debug lines), from green (start) to blue.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list

SCENE_ENVS = ("tiago-reach", "tiago-shelf")

#: Standard deviation (rad/s) of the untrained Gaussian policy drawn by ``--policy random``
#: (the thesis' initial standard deviation, Tables A.8 and A.12).
RANDOM_POLICY_STD = 1.0

#: At most this many spheres are drawn along a trace (evenly spaced along the steps).
MAX_TRACE_SPHERES = 200


@app.callback(invoke_without_command=True)
def show(
    out: str = typer.Option(..., "--out", help="Output PNG file."),
    env: str = typer.Option("tiago-shelf", help="Scene: tiago-reach or tiago-shelf."),
    seed: int = typer.Option(0, help="Seed of the episode (goal and start configuration) and of the random policy."),
    trace: bool = typer.Option(False, "--trace", help="Run a policy and draw the end-effector trajectory."),
    steps: Optional[int] = typer.Option(None, help="Control steps of the trace (default: the env's horizon).", show_default=False),
    policy: str = typer.Option("random", help="'random' (Gaussian, σ = 1 rad/s, clipped) or the path of a saved Stable-Baselines3 PPO model (.zip)."),
    width: int = typer.Option(800, help="Image width in pixels."),
    height: int = typer.Option(600, help="Image height in pixels."),
) -> None:
    """Render the robot, the scene and the goal (optionally an end-effector trace) into a PNG."""
    from taskexp.envs import get_env_spec

    spec = get_env_spec(env)
    if env not in SCENE_ENVS:
        raise TaskexpError(f"{env} has no 3-D scene to render; choose one of: {', '.join(SCENE_ENVS)} "
                           "(for planar traces use `taskexp plot traces`)")
    if width < 16 or height < 16 or width > 4096 or height > 4096:
        raise TaskexpError(f"--width and --height must lie in [16, 4096], got {width}×{height}")
    steps = spec.horizon if steps is None else steps
    if steps <= 0:
        raise TaskexpError(f"--steps must be positive, got {steps}")
    if not trace and policy != "random":
        raise TaskexpError("--policy needs --trace")
    image = render_scene(spec.gym_id, seed, steps if trace else 0, policy, width, height)
    _write_png(image, out)
    typer.echo(f"wrote {out}")


def render_scene(gym_id: str, seed: int, steps: int, policy: str, width: int, height: int) -> np.ndarray:
    """Reset ``gym_id`` with ``seed``, run ``steps`` steps of ``policy`` and render the scene.

    :return: RGB image ``(height, width, 3)``, ``uint8``.
    """
    import gymnasium as gym

    act = _policy(policy, seed) if steps else None
    env = gym.make(gym_id)
    try:
        observation, info = env.reset(seed=seed)
        positions = [info["ee_position"]]
        for _ in range(steps):
            observation, _, terminated, truncated, info = env.step(act(observation, env.action_space))
            positions.append(info["ee_position"])
            if terminated or truncated:
                break
        scene = env.unwrapped
        if steps:
            _draw_trace(scene, np.array(positions))
        return scene.render_image(width, height)
    finally:
        env.close()


def _policy(policy: str, seed: int):
    """``act(observation, action_space) -> action`` for ``--policy``."""
    if policy == "random":
        rng = np.random.default_rng([seed, 2])

        def act(observation, space):
            return np.clip(RANDOM_POLICY_STD * rng.standard_normal(space.shape), space.low, space.high).astype(np.float32)

        return act
    path = Path(policy)
    if not path.is_file():
        raise TaskexpError(f"--policy must be 'random' or a saved model file; {policy} does not exist")
    try:
        from stable_baselines3 import PPO

        model = PPO.load(str(path), device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a foreign or damaged file
        raise TaskexpError(f"cannot load a Stable-Baselines3 PPO model from {policy}: {exc}".splitlines()[0]) from None

    def act(observation, space):
        action, _ = model.predict(observation, deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(space.shape)

    return act


def _draw_trace(scene, positions: np.ndarray) -> None:
    """Small visual-only spheres along the end-effector path, green at the start to blue."""
    chosen = np.unique(np.linspace(0, len(positions) - 1, min(len(positions), MAX_TRACE_SPHERES)).round().astype(int))
    for rank, index in enumerate(chosen):
        blend = rank / max(len(chosen) - 1, 1)
        colour = (0.1, 0.75 * (1 - blend) + 0.2 * blend, 0.2 * (1 - blend) + 0.95 * blend, 1.0)
        scene.add_visual_sphere(positions[index], 0.03 if rank == 0 else 0.012, colour)


def _write_png(image: np.ndarray, out: str) -> None:
    if not out.lower().endswith(".png"):
        raise TaskexpError(f"--out must name a .png file, got {out}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image

    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        matplotlib.image.imsave(out, image)
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}: {exc.strerror or exc}") from None
