"""One episode of a stored policy, rendered frame by frame (``taskexp show --job``, issue 19).

The episode is the one :func:`taskexp.trainers.policies.evaluate_stored` evaluates with one episode,
mode and seed, i.e. what ``taskexp evaluate --job ID --episodes 1 --mode M --seed N`` evaluates: an
:class:`EpisodeRecorder` wraps the evaluation's vector environment and keeps its first copy's joint
angles, end-effector positions and rewards, so the return drawn is that evaluation's return, exactly
(:func:`record_episode` checks it). With the run's evaluation seed (the default of both commands) and
the deterministic mode it is the first episode of the run's final deterministic evaluation (every copy
of a reaching run faces the run's trial; a shelf evaluation's copy 0 draws its episodes from that seed);
a stochastic one-episode evaluation draws its own action noise for its one copy.

Frames: frame 0 shows the start, frame ``k`` the state after step ``steps[k]``
(:func:`frame_steps`: every ``stride``-th step and always the last). Renderers:

* the planar arm: matplotlib (Agg, blitting the moving artists over a drawn background): the arm,
  the goal disc, the end-effector trace so far and the workspace circle (timed by hand: ~7 ms a
  480×360 frame);
* a 3-D scene (TIAGo, ``reach`` with ``--robot``): PyBullet's TinyRenderer camera of
  :meth:`TiagoEnv.render_image <taskexp.envs.tiago.base.TiagoEnv.render_image>` (offscreen, no
  display), the arm teleported to each recorded configuration, the trace as visual-only spheres
  (timed by hand on one core at load average 2.8: ~24 ms a 320×240, ~48 ms a 480×360 frame;
  matplotlib's 3-D axes took ~70 ms a 480×360 frame for the link positions alone, without the robot's
  meshes or the shelf, so they are not used).

Every frame carries a caption with the step and the return so far. :func:`write_frames` writes an
animated GIF (Pillow, a fast-octree palette per frame) or a PNG grid of the frames, by the suffix,
through a temporary file moved into place: a failed write leaves nothing behind.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from taskexp import validation as check
from taskexp.errors import ConfigError, TaskexpError
from taskexp.reporting.traces import arm_points
from taskexp.storage.atomic import atomic_file

if TYPE_CHECKING:  # pragma: no cover
    from PIL import Image

    from taskexp.agents.config import RunConfig
    from taskexp.agents.evaluation import Evaluation
    from taskexp.robots import Robot

#: Output formats: an animated GIF or a PNG grid of frames.
EPISODE_FORMATS = ("gif", "png")
#: Default stride of a GIF: every step of the planar arm, every 5th step of a PyBullet scene (a frame
#: costs ~7 ms there, 25–50 ms here).
GIF_STRIDE = {False: 1, True: 5}
#: Frames of a default PNG grid (evenly spaced, start and last step included) and its columns.
GRID_FRAMES, GRID_COLUMNS = 6, 6
#: Most frames of a PNG grid, and most pixels (frames × width × height) of a GIF (held in memory).
MAX_GRID_FRAMES, MAX_GIF_PIXELS = 60, 10**8
#: Default frame size in pixels, and the smallest and largest side.
FRAME_SIZE, FRAME_SIDES = (480, 360), (64, 2048)
#: Highest frame rate (GIF frame times are in 10 ms units; viewers slow down frames shorter than 20 ms).
MAX_FPS = 50.0
#: At most this many spheres mark the trace in a 3-D scene (one at each frame's step, thinned out beyond).
MAX_TRACE_MARKERS = 200


@dataclass(frozen=True)
class Episode:
    """One recorded episode of the first copy of a vector environment.

    :param q: joint angles ``(steps + 1, n)``, the start first.
    :param goal: the episode's goal ``(m,)``.
    :param rewards: the reward of every step ``(steps,)``.
    :param robot: the environment's robot (its kinematics and control period).
    :param goal_radius: radius of the goal region.
    """

    q: np.ndarray
    goal: np.ndarray
    rewards: np.ndarray
    robot: Robot
    goal_radius: float

    @property
    def steps(self) -> int:
        return len(self.rewards)

    @property
    def ee(self) -> np.ndarray:
        """End-effector positions ``(steps + 1, m)`` (the robot's kinematics, as the environments' infos)."""
        return np.asarray(self.robot.fk(self.q))

    @property
    def in_goal(self) -> np.ndarray:
        """Whether the end effector is in the goal region ``(steps + 1,)``."""
        return np.linalg.norm(self.ee - self.goal, axis=-1) <= self.goal_radius

    @property
    def returns(self) -> np.ndarray:
        """The undiscounted return after each step ``(steps + 1,)``, 0 at the start."""
        return np.concatenate([[0.0], np.cumsum(self.rewards, dtype=float)])


class EpisodeRecorder(VecEnvWrapper):
    """A transparent wrapper that records the first episode of copy 0 after every ``reset``.

    A reset starts a new recording; :meth:`episode` is the last one that ran to its end (a
    deterministic shelf evaluation runs a stochastic one first, on the same copies; the batched trainer
    resets its copies once more after an evaluation); steps after copy 0's episode ended (its
    auto-reset) are not recorded. The joint angles and goal come from the copy's info dicts (``q``, ``goal``: every
    task's vector environment); where they are left empty (the batched trainer's planar group, whose
    step infos carry only what PPO reads) from its ``q``/``goal`` arrays, and after the episode's last
    step, when the copy has restarted already, from its terminal ``[sin q, cos q]`` observation (float32).
    """

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self._q: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._goal: np.ndarray | None = None
        self._open = False
        self._last: Episode | None = None

    def reset(self):
        observations = self.venv.reset()
        q, self._goal = self._state(self.venv.reset_infos[0])
        self._q, self._rewards, self._open = [q], [], True
        return observations

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        if self._open:
            self._q.append(self._state(infos[0], bool(dones[0]))[0])
            self._rewards.append(float(rewards[0]))
            if dones[0]:
                self._open = False
                self._last = Episode(np.stack(self._q), np.array(self._goal), np.array(self._rewards),
                                     self.venv.get_attr("robot", [0])[0],
                                     float(self.venv.get_attr("goal_radius", [0])[0]))
        return observations, rewards, dones, infos

    def _state(self, info: dict, done: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Copy 0's joint angles and goal after a reset or step with ``info`` (``done``: its episode ended)."""
        if "q" in info:
            return np.array(info["q"], dtype=float), np.array(info["goal"], dtype=float)
        if done:  # restarted already: the state the episode ended in is its terminal observation's
            sines, cosines = np.split(np.asarray(info["terminal_observation"], dtype=float), 2)
            return np.arctan2(sines, cosines), np.array(self._goal, dtype=float)
        return (np.array(self.venv.get_attr("q", [0])[0], dtype=float),
                np.array(self.venv.get_attr("goal", [0])[0], dtype=float))

    def episode(self) -> Episode:
        """The last episode recorded to its end."""
        if self._last is None:
            raise TaskexpError("the evaluation did not run one whole episode on its first copy")
        return self._last


def record_episode(run: RunConfig, blob: bytes, format: str, deterministic: bool,
                   seed: int) -> tuple[Episode, Evaluation]:
    """The episode of a one-episode evaluation of a stored policy, and that evaluation.

    :param run: the training run whose policy it is.
    :param blob: the policy's bytes; ``format`` its format (:mod:`taskexp.agents.policies`).
    :param deterministic: the mean action (else actions sampled as the policy explores).
    :param seed: the evaluation seed (:func:`~taskexp.trainers.policies.evaluate_stored`).
    """
    from taskexp.trainers.policies import evaluate_stored

    recorders: list[EpisodeRecorder] = []

    def observe(env: VecEnv) -> VecEnv:
        recorders.append(EpisodeRecorder(env))
        return recorders[-1]

    evaluation = evaluate_stored(run, blob, format, 1, deterministic, seed, observe)
    episode = recorders[-1].episode()
    if episode.returns[-1] != evaluation.mean_return:
        raise TaskexpError(f"the recorded episode's return {episode.returns[-1]:g} is not the evaluation's "
                           f"{evaluation.mean_return:g}")
    return episode, evaluation


def frame_steps(steps: int, stride: int) -> np.ndarray:
    """The steps shown: ``0, stride, 2·stride, …`` and always ``steps`` (the last)."""
    return np.unique(np.append(np.arange(0, steps + 1, stride), steps))


# ---- renderers -----------------------------------------------------------------------------------


def planar_frames(episode: Episode, steps: Sequence[int], width: int, height: int) -> Iterator[np.ndarray]:
    """RGB frames ``(height, width, 3)`` of the planar arm at ``steps`` (matplotlib, blitting)."""
    from taskexp.reporting.plots import pyplot

    if episode.ee.shape[1] != 2 or arm_points(episode.robot, episode.q[0]) is None:
        raise TaskexpError(f"cannot draw robot {episode.robot.name}: neither a planar arm nor a 3-D scene")
    plt = pyplot()
    dpi = 100
    fig, ax = plt.subplots(figsize=(width / dpi, height / dpi), dpi=dpi)
    try:
        low, high = episode.robot.workspace_bounds()
        reach = float(np.max(np.abs(np.concatenate([low, high]))))
        ax.add_patch(plt.Circle((0.0, 0.0), reach, fill=False, ls="--", color="0.7", lw=0.8))
        ax.add_patch(plt.Circle(tuple(episode.goal), episode.goal_radius, color="tab:red", alpha=0.3, lw=0))
        ax.plot(*episode.ee[0], "*", color="tab:green", ms=10, label="start")
        ax.set_xlim(-1.05 * reach, 1.05 * reach)
        ax.set_ylim(-1.05 * reach, 1.05 * reach)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        fig.subplots_adjust(left=0.02, right=0.98, bottom=0.06, top=0.9)
        trace, = ax.plot([], [], "-", color="tab:blue", lw=1.0, animated=True)
        arm, = ax.plot([], [], "-o", color="0.25", lw=3, ms=4, animated=True)
        tip, = ax.plot([], [], "o", ms=7, animated=True)
        fig.canvas.draw()
        background = fig.canvas.copy_from_bbox(fig.bbox)
        for step in steps:
            fig.canvas.restore_region(background)
            trace.set_data(episode.ee[: step + 1, 0], episode.ee[: step + 1, 1])
            points = cast(np.ndarray, arm_points(episode.robot, episode.q[step]))  # a planar arm: checked above
            arm.set_data(points[:, 0], points[:, 1])
            tip.set_data([episode.ee[step, 0]], [episode.ee[step, 1]])
            tip.set_color("tab:green" if episode.in_goal[step] else "tab:orange")
            for artist in (trace, arm, tip):
                ax.draw_artist(artist)
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    finally:
        plt.close(fig)


def scene_frames(run: RunConfig, episode: Episode, steps: Sequence[int], width: int,
                 height: int) -> Iterator[np.ndarray]:
    """RGB frames ``(height, width, 3)`` of the run's 3-D scene at ``steps`` (PyBullet TinyRenderer; the arm
    teleported to each recorded configuration, the goal ball, the trace so far as small spheres)."""
    from taskexp.agents.environments import make_vec_env

    env = make_vec_env(run.env_id, 1, seed=run.seed)  # PyBullet, whatever engine the run used: only to draw
    try:
        scene = env.get_attr("unwrapped", [0])[0]
        scene.goal = np.array(episode.goal, dtype=float)
        marked = set(np.asarray(steps)[:: max(1, math.ceil(len(steps) / MAX_TRACE_MARKERS))].tolist())
        for rank, step in enumerate(steps):
            if step in marked:
                start = rank == 0
                scene.sim.add_visual_sphere(episode.ee[step], 0.03 if start else 0.012,
                                            (0.1, 0.75, 0.2, 1.0) if start else (0.1, 0.35, 0.9, 1.0))
            scene.sim.set_joint_angles(episode.q[step])
            yield scene.render_image(width, height)
    finally:
        env.close()


@functools.lru_cache(maxsize=8)
def _font(size: int):
    """Pillow's bundled font (no file is read or downloaded) at ``size`` pixels."""
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def caption(image: np.ndarray, text: str) -> Image.Image:
    """``image`` as a Pillow image with ``text`` in a white box at the top left."""
    from PIL import Image, ImageDraw

    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    font = _font(max(10, picture.height // 28))
    left, top, right, bottom = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((left - 3, top - 2, right + 3, bottom + 2), fill=(255, 255, 255))
    draw.text((6, 4), text, fill=(0, 0, 0), font=font)
    return picture


# ---- files ------------------------------------------------------------------------------------


def output_path(out: str) -> Path:
    """``out`` checked before anything is computed: a ``.gif`` or ``.png`` file (not a directory) that can be
    written: its nearest existing folder is writable, and an existing file there is writable too."""
    path = Path(check.output_file("out", out, EPISODE_FORMATS))
    if path.exists() and not (path.is_file() and os.access(path, os.W_OK)):
        raise TaskexpError(f"cannot write {out}: not a writable file")
    folder = path.absolute().parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise TaskexpError(f"cannot write {out}: {folder} is not a writable folder")
    return path


def write_frames(frames: Sequence[Image.Image], out: Path, fps: float) -> None:
    """An animated GIF of ``frames`` at ``fps`` (looping), or for ``.png`` a grid of them (up to
    :data:`GRID_COLUMNS` a row), written atomically."""
    from PIL import Image

    try:
        with atomic_file(out, prefix=f".{out.name}-") as temporary:
            if out.suffix.lower() == ".gif":
                palette = [frame.quantize(255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
                           for frame in frames]
                palette[0].save(temporary, format="GIF", save_all=True, append_images=palette[1:], loop=0,
                                duration=round(1000 / fps))
            else:
                columns = min(GRID_COLUMNS, len(frames))
                width, height = frames[0].size
                grid = Image.new("RGB", (columns * width, -(-len(frames) // columns) * height), (255, 255, 255))
                for index, frame in enumerate(frames):
                    grid.paste(frame, ((index % columns) * width, (index // columns) * height))
                grid.save(temporary, format="PNG")
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}: {exc.strerror or exc}") from None


# ---- the request ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeMovie:
    """How an episode is drawn, checked where it is built (before any job is read).

    :param out: the file: ``.gif`` (animated) or ``.png`` (a grid of frames).
    :param stride: draw every ``stride``-th step (and the last), in [1, 10⁵]; ``None``: :data:`GIF_STRIDE`
        for a GIF, :data:`GRID_FRAMES` evenly spaced frames for a PNG.
    :param width: frame width in pixels, in :data:`FRAME_SIDES`.
    :param height: frame height in pixels.
    :param fps: frames per second of a GIF, in (0, 50]; ``None``: real time (the control period × stride).
    """

    out: str
    stride: int | None = None
    width: int = FRAME_SIZE[0]
    height: int = FRAME_SIZE[1]
    fps: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", str(output_path(self.out)))
        if self.stride is not None:
            check.whole("stride", self.stride, 1, 10**5)
        for side in ("width", "height"):
            check.whole(side, getattr(self, side), *FRAME_SIDES)
        if self.fps is not None:
            fps = float(self.fps)
            if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
                raise ConfigError("fps", f"must be a number in (0, {MAX_FPS:g}], got {self.fps!r}")

    @property
    def gif(self) -> bool:
        return Path(self.out).suffix.lower() == ".gif"

    def steps_shown(self, steps: int, scene: bool) -> np.ndarray:
        """The steps an episode of ``steps`` steps is drawn at (checked against the frame limits)."""
        if self.stride is not None:
            stride = self.stride
        elif self.gif:
            stride = GIF_STRIDE[scene]
        else:
            stride = max(1, math.ceil(steps / (GRID_FRAMES - 1)))
        shown = frame_steps(steps, stride)
        if self.gif and len(shown) * self.width * self.height > MAX_GIF_PIXELS:
            raise ConfigError("stride", f"gives {len(shown)} frames of {self.width}×{self.height} pixels, more than "
                                        f"{MAX_GIF_PIXELS:,} pixels in all: give a larger --stride or smaller frames")
        if not self.gif and len(shown) > MAX_GRID_FRAMES:
            raise ConfigError("stride", f"gives {len(shown)} frames, a PNG grid holds at most {MAX_GRID_FRAMES}")
        return shown

    def draw(self, run: RunConfig, episode: Episode, shown: np.ndarray, label: Callable[[int], str]) -> None:
        """Render ``episode`` of ``run`` at the steps ``shown`` (:meth:`steps_shown`), each frame captioned
        ``label(step)``, and write :attr:`out`."""
        from taskexp.envs import get_env_spec

        steps = [int(step) for step in shown]
        if get_env_spec(run.env).scene:
            images = scene_frames(run, episode, steps, self.width, self.height)
        else:
            images = planar_frames(episode, steps, self.width, self.height)
        frames = [caption(image, label(step)) for step, image in zip(steps, images, strict=True)]
        stride = steps[1] - steps[0] if len(steps) > 1 else 1
        fps = self.fps if self.fps is not None else min(MAX_FPS, 1.0 / (episode.robot.control_dt * stride))
        write_frames(frames, Path(self.out), fps)
