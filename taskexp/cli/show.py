"""``taskexp show``: a picture of a TIAGo scene (thesis Figs. 4.4b, 5.1 and 5.7), rendered headless, or an
episode of a stored policy (``--job``).

A scene picture is a thin layer over :class:`taskexp.reporting.requests.ScenePictureRequest` (validation)
and :mod:`taskexp.envs.tiago.pictures` (rendering): ``--trace`` runs a policy for ``--steps`` control
steps first and draws the end-effector path; ``--bias-init`` draws TSB's initial bias distributions into
the scene, one panel each (Fig. 5.7, :func:`taskexp.reporting.ch5_figures.plot_bias_initialisation`).

``--job ID`` renders one episode of training job ID's stored final policy instead (:mod:`taskexp.reporting.episodes`):
the episode ``taskexp evaluate --job ID --episodes 1`` evaluates with the same ``--mode`` and seed
(``--episode-seed``), as an animated GIF or a PNG grid of frames by the suffix of ``--out``. The job's
environment, method and policy come from the database; nothing is stored.
"""

from __future__ import annotations

import time
from typing import Any

import typer

from taskexp.cli.common import DbOption, EeLinkOption, Physics, PhysicsOption, RobotOption
from taskexp.errors import TaskexpError

app = typer.Typer(add_completion=False, subcommand_metavar="")  # a single command: no sub-commands to list

@app.callback(invoke_without_command=True)
def show(
    out: str = typer.Option(..., "--out", help="Output file: .png (a scene picture, or with --job a grid of frames) "
                                               "or, with --job, .gif (an animation)."),
    env: str | None = typer.Option(None, show_default=False, help=(
        "Scene: an environment with a 3-D scene (tiago-reach, tiago-shelf, reach with --robot); default tiago-shelf.")),
    seed: int | None = typer.Option(None, show_default=False, help=(
        "Seed of the episode (goal and start configuration) and of the random policy; default 0.")),
    trace: bool = typer.Option(False, "--trace", help="Run a policy and draw the end-effector trajectory."),
    steps: int | None = typer.Option(None, help="Control steps of the trace (default: the env's horizon).",
                                     show_default=False),
    policy: str | None = typer.Option(None, show_default=False, help=(
        "'random' (Gaussian, σ = 1 rad/s, clipped; the default) or the path of a saved Stable-Baselines3 PPO "
        "model (.zip).")),
    bias_init: str | None = typer.Option(None, "--bias-init", show_default=False, help=(
        "Draw TSB's initial bias distribution (centre and 2σ sphere, with the goal region) into the scene instead of "
        "the goal (thesis Fig. 5.7): well-informed, shifted, wide, or a comma list for one panel each.")),
    width: int | None = typer.Option(None, show_default=False,
                                     help="Image width in pixels (default 800; a frame of --job: 480)."),
    height: int | None = typer.Option(None, show_default=False,
                                      help="Image height in pixels (default 600; a frame of --job: 360)."),
    physics: Physics | None = PhysicsOption,
    robot: str | None = RobotOption,
    ee_link: str | None = EeLinkOption,
    job: int | None = typer.Option(None, "--job", show_default=False, help=(
        "Render an episode of this finished training job's stored policy instead (`taskexp jobs`): planar arm or "
        "3-D scene, from the job's own configuration.")),
    db: str | None = DbOption,
    mode: str | None = typer.Option(None, show_default=False, help=(
        "With --job: deterministic (the mean action; the default) or stochastic (actions sampled as the policy "
        "explores).")),
    episode_seed: int | None = typer.Option(None, "--episode-seed", show_default=False, help=(
        "With --job: the evaluation seed of the episode, as `taskexp evaluate --seed` (default: the run's, "
        "seed + 1,000,003: the final evaluation's first episode).")),
    stride: int | None = typer.Option(None, show_default=False, help=(
        "With --job: draw every stride-th step and the last (default: a GIF every step of the planar arm, every "
        "5th of a 3-D scene; a PNG 6 frames).")),
    fps: float | None = typer.Option(None, show_default=False,
                                     help="With --job: frames per second of a GIF, at most 50 (default: real time)."),
) -> None:
    """Render the robot, the scene and the goal (optionally an end-effector trace or TSB's initial bias) into a
    PNG; with --job, an episode of a stored policy into a GIF or a PNG grid of frames."""
    if job is None:
        _refuse_without_job(db=db, mode=mode, episode_seed=episode_seed, stride=stride, fps=fps)
        _scene_picture(out, env, seed, trace, steps, policy, bias_init, width, height, physics, robot, ee_link)
    else:
        _refuse_with_job(env=env, seed=seed, trace=trace, steps=steps, policy=policy, bias_init=bias_init,
                         physics=physics, robot=robot, ee_link=ee_link)
        _episode(out, job, db, mode, episode_seed, stride, width, height, fps)


def _refuse_with_job(**given) -> None:
    """A scene picture's options have no meaning for an episode of a job (its configuration says)."""
    used = [name for name, value in given.items() if value not in (None, False)]
    if used:
        flags = ", ".join(f"--{name.replace('_', '-')}" for name in used)
        raise TaskexpError(f"{flags} cannot be combined with --job: the job's stored configuration names its "
                           "environment (use --episode-seed for the episode)")


def _refuse_without_job(**given) -> None:
    used = [name for name, value in given.items() if value is not None]
    if used:
        raise TaskexpError(f"{', '.join('--' + name.replace('_', '-') for name in used)} needs --job "
                           "(an episode of a stored policy)")


def _scene_picture(out: str, env: str | None, seed: int | None, trace: bool, steps: int | None, policy: str | None,
                   bias_init: str | None, width: int | None, height: int | None, physics: Physics | None,
                   robot: str | None, ee_link: str | None) -> None:
    from taskexp.envs import env_id
    from taskexp.reporting.requests import ScenePictureRequest

    given: dict[str, Any] = {"seed": seed, "policy": policy, "width": width, "height": height}  # else the defaults
    scene = env_id(ScenePictureRequest.env if env is None else env, robot, ee_link)  # reach[panda]: arm and goal
    bias_inits = () if bias_init is None else tuple(bias_init.split(","))
    request = ScenePictureRequest(out, scene, trace=trace, steps=steps, bias_inits=bias_inits, physics=physics,
                                  **{name: value for name, value in given.items() if value is not None})
    request.draw()
    typer.echo(f"wrote {request.out}")


def _episode(out: str, job_id: int, db: str | None, mode: str | None, episode_seed: int | None, stride: int | None,
             width: int | None, height: int | None, fps: float | None) -> None:
    from taskexp import validation as check
    from taskexp.envs import get_env_spec
    from taskexp.jobs.evaluate import MAX_EVAL_SEED, evaluation_request
    from taskexp.reporting.episodes import FRAME_SIZE, EpisodeMovie, record_episode
    from taskexp.storage import Database

    movie = EpisodeMovie(out, stride, FRAME_SIZE[0] if width is None else width,
                         FRAME_SIZE[1] if height is None else height, fps)
    if episode_seed is not None:
        check.seed(episode_seed, "episode_seed", MAX_EVAL_SEED)
    mode = mode or "deterministic"
    request = evaluation_request(Database(db, create=False, readonly=True), job_id, 1, mode, episode_seed)
    run = request.run
    shown = movie.steps_shown(run.horizon, get_env_spec(run.env).scene)
    episode, _ = record_episode(run, request.blob, request.policy["format"], mode == "deterministic", request.seed)
    returns = episode.returns

    def label(step: int) -> str:
        return f"job {job_id} {run.method} {mode}: step {step}/{episode.steps}, return {returns[step]:g}"

    started = time.perf_counter()
    movie.draw(run, episode, shown, label)
    typer.echo(f"wrote {movie.out}: job {job_id} ({run.method} on {run.env_id}), {mode} episode of seed "
               f"{request.seed}: return {returns[-1]:g} in {episode.steps} steps; {len(shown)} frames "
               f"({time.perf_counter() - started:.1f} s to draw and write)")
