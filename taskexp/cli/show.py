"""``taskexp show``: a picture of a TIAGo scene (thesis Figs. 4.4b, 5.1 and 5.7), rendered headless.

A thin layer over :class:`taskexp.reporting.requests.ScenePictureRequest` (validation) and
:mod:`taskexp.envs.tiago.pictures` (rendering): ``--trace`` runs a policy for
``--steps`` control steps first and draws the end-effector path; ``--bias-init`` draws TSB's
initial bias distributions into the scene, one panel each (Fig. 5.7,
:func:`taskexp.reporting.ch5_figures.plot_bias_initialisation`).
"""

from __future__ import annotations

import typer

from taskexp.cli.common import EeLinkOption, Physics, PhysicsOption, RobotOption

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list


@app.callback(invoke_without_command=True)
def show(
    out: str = typer.Option(..., "--out", help="Output PNG file."),
    env: str = typer.Option("tiago-shelf", help="Scene: an environment with a 3-D scene (tiago-reach, tiago-shelf, "
                                                "reach with --robot)."),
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
    physics: Physics | None = PhysicsOption,
    robot: str | None = RobotOption,
    ee_link: str | None = EeLinkOption,
) -> None:
    """Render the robot, the scene and the goal (optionally an end-effector trace or TSB's initial bias) into a PNG."""
    from taskexp.envs import env_id
    from taskexp.reporting.requests import ScenePictureRequest

    env = env_id(env, robot, ee_link)  # reach[panda]: the arm and its goal region
    bias_inits = () if bias_init is None else tuple(bias_init.split(","))
    request = ScenePictureRequest(out, env, seed, trace, steps, policy, bias_inits, width, height, physics)
    request.draw()
    typer.echo(f"wrote {request.out}")
