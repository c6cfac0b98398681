"""``taskexp show``: a picture of a TIAGo scene (thesis Figs. 4.4b, 5.1 and 5.7), rendered headless.

A thin layer over :mod:`taskexp.envs.tiago.pictures`: ``--trace`` runs a policy for
``--steps`` control steps first and draws the end-effector path; ``--bias-init`` draws TSB's
initial bias distributions into the scene, one panel each (Fig. 5.7,
:func:`taskexp.reporting.ch5_figures.plot_bias_initialisation`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from taskexp.errors import TaskexpError

if TYPE_CHECKING:
    import numpy as np

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def show(
    out: str = typer.Option(..., "--out", help="Output PNG file."),
    env: str = typer.Option("tiago-shelf", help="Scene: an environment with a 3-D scene (tiago-reach, tiago-shelf)."),
    seed: int = typer.Option(0, help="Seed of the episode (goal and start configuration) and of the random policy."),
    trace: bool = typer.Option(False, "--trace", help="Run a policy and draw the end-effector trajectory."),
    steps: int | None = typer.Option(None, help="Control steps of the trace (default: the env's horizon).",
                                     show_default=False),
    policy: str = typer.Option("random", help="'random' (Gaussian, σ = 1 rad/s, clipped) or the path of a saved "
                               "Stable-Baselines3 PPO model (.zip)."),
    bias_init: str | None = typer.Option(None, "--bias-init", show_default=False, help=(
        "Draw TSB's initial bias distribution (centre and 2σ sphere, with the goal region) into the scene instead of "
        "the goal (thesis Fig. 5.7): well-informed, shifted, wide, or a comma list for one panel each.")),
    width: int = typer.Option(800, help="Image width in pixels."),
    height: int = typer.Option(600, help="Image height in pixels."),
) -> None:
    """Render the robot, the scene and the goal (optionally an end-effector trace or TSB's initial bias) into a PNG."""
    from taskexp.envs import ENVIRONMENTS, get_env_spec

    spec = get_env_spec(env)
    if not spec.scene:
        scenes = ", ".join(name for name, other in ENVIRONMENTS.items() if other.scene)
        raise TaskexpError(f"{env} has no 3-D scene to render; choose one of: {scenes} "
                           "(for planar traces use `taskexp plot traces`)")
    if width < 16 or height < 16 or width > 4096 or height > 4096:
        raise TaskexpError(f"--width and --height must lie in [16, 4096], got {width}×{height}")
    steps = spec.horizon if steps is None else steps
    if steps <= 0:
        raise TaskexpError(f"--steps must be positive, got {steps}")
    if not trace and policy != "random":
        raise TaskexpError("--policy needs --trace")
    if not out.lower().endswith(".png"):
        raise TaskexpError(f"--out must name a .png file, got {out}")
    priors = _bias_priors(env, bias_init)
    from taskexp.envs.tiago.pictures import random_policy, saved_policy, scene_picture

    act = random_policy(seed) if policy == "random" else saved_policy(policy)
    image, camera = scene_picture(spec.gym_id, seed, width, height, steps if trace else 0, act,
                                  show_goal=not priors)
    if priors:
        from taskexp.methods.bias_init import goal_region
        from taskexp.reporting.ch5_figures import plot_bias_initialisation

        plot_bias_initialisation(priors, goal_region(env), image, camera, out,
                                 title=f"{env}: initial bias distributions of TSB, centre and 2σ sphere (blue); "
                                       f"goal region (red)")
    else:
        _write_png(image, out)
    typer.echo(f"wrote {out}")


def _bias_priors(env: str, bias_init: str | None) -> list:
    """The initial bias distributions named by ``--bias-init`` (a comma list), validated before rendering."""
    if bias_init is None:
        return []
    from taskexp.methods.bias_init import bias_prior

    names = [part.strip() for part in bias_init.split(",")]
    return [bias_prior(env, name) for name in dict.fromkeys(names)]


def _write_png(image: np.ndarray, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image

    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        matplotlib.image.imsave(out, image)
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}: {exc.strerror or exc}") from None
