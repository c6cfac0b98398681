"""``taskexp show``: a picture of a TIAGo scene (thesis Figs. 4.4b and 5.1), rendered headless.

A thin layer over :mod:`taskexp.envs.tiago.pictures`: ``--trace`` runs a policy for
``--steps`` control steps first and draws the end-effector path.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from taskexp.errors import TaskexpError

if TYPE_CHECKING:
    import numpy as np

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list

SCENE_ENVS = ("tiago-reach", "tiago-shelf")


@app.callback(invoke_without_command=True)
def show(
    out: str = typer.Option(..., "--out", help="Output PNG file."),
    env: str = typer.Option("tiago-shelf", help="Scene: tiago-reach or tiago-shelf."),
    seed: int = typer.Option(0, help="Seed of the episode (goal and start configuration) and of the random policy."),
    trace: bool = typer.Option(False, "--trace", help="Run a policy and draw the end-effector trajectory."),
    steps: int | None = typer.Option(None, help="Control steps of the trace (default: the env's horizon).",
                                     show_default=False),
    policy: str = typer.Option("random", help="'random' (Gaussian, σ = 1 rad/s, clipped) or the path of a saved "
                               "Stable-Baselines3 PPO model (.zip)."),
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
    from taskexp.envs.tiago.pictures import random_policy, saved_policy, scene_image

    act = random_policy(seed) if policy == "random" else saved_policy(policy)
    image = scene_image(spec.gym_id, seed, width, height, steps if trace else 0, act)
    _write_png(image, out)
    typer.echo(f"wrote {out}")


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
