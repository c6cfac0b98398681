"""Figure requests: what ``taskexp plot samples``, ``plot traces`` and ``show`` ask for, validated once where
the request is built, and drawn with :meth:`~FigureRequest.draw`.

Every value is checked with the neutral field names of :mod:`taskexp.validation` (a
:class:`~taskexp.errors.ConfigError`, shown by the CLI with the field as its flag), before anything is
computed or written. The figures: sample patterns of the sampling methods at one configuration (thesis
Fig. 4.7, :func:`taskexp.reporting.plots.plot_sample_patterns`), end-effector traces of the random policy
per NSR (Fig. 4.9, :mod:`taskexp.reporting.traces`) and pictures of a TIAGo scene (Figs. 4.4b, 5.1; with
TSB's initial bias distributions, Fig. 5.7: :mod:`taskexp.envs.tiago.pictures`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, cast

import numpy as np

from taskexp import validation as check
from taskexp.errors import ConfigError, TaskexpError

#: Most samples (and reference configurations) per method of a sample-pattern figure.
MAX_PATTERN_SAMPLES = 10**5
#: Most control steps of a trace (a trace is one Python step per control step; the thesis: 300).
MAX_TRACE_STEPS = 10**5
#: Largest joint-space standard deviation σ_old of a trace, in rad/s (every action beyond the
#: limits is clipped; the thesis: 1.0).
MAX_TRACE_STD = 1e3
#: Smallest and largest side of a scene picture, in pixels.
PICTURE_SIDES = (16, 4096)


@dataclass(frozen=True)
class FigureRequest(ABC):
    """A figure to write.

    :param out: the file; its suffix names the format (one of :attr:`FORMATS`). Checked so that the file
        written is the one named (matplotlib would write ``x`` as ``x.png`` and ``.`` as ``.png``).
    """

    out: str
    FORMATS: ClassVar[tuple[str, ...]] = check.FIGURE_FORMATS

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", check.output_file("out", self.out, self.FORMATS))

    @abstractmethod
    def draw(self) -> None:
        """Compute the figure and write it to :attr:`out`."""


def _configuration(field: str, q: tuple[float, ...] | None, n: int) -> tuple[float, ...] | None:
    return None if q is None else check.numbers_in(field, q, length=n)


@dataclass(frozen=True)
class SamplePatternsRequest(FigureRequest):
    """Task-space sample patterns of joint noise and the Jacobian methods at one configuration (Fig. 4.7).

    :param env: an environment with a planar (m = 2) robot.
    :param q: the joint configuration (default: a draw of ``default_rng(seed)``).
    :param norm: ``E‖u‖²`` of every method, in (0, 10⁶] (:data:`~taskexp.exploration.measure.MAX_NORM`).
    :param samples: samples per method, in [2, 10⁵].
    :param seed: seed of the configuration and of the noise.
    :param norm_scaling: ``mean`` (σ_v of a Jacobian method from ``configs`` configurations, as in
        ``taskexp entropy --seed``) or ``per-config`` (exact at ``q``).
    :param configs: random configurations (seeded like ``taskexp entropy``) that fix σ_v under ``mean``.
    """

    env: str = "planar-reach"
    q: tuple[float, ...] | None = None
    norm: float = 0.5
    samples: int = 200
    seed: int = 0
    norm_scaling: str = "mean"
    configs: int = 100

    def __post_init__(self) -> None:
        from taskexp.exploration.measure import MAX_NORM, robot_for_env
        from taskexp.exploration.noise import NORM_SCALINGS

        super().__post_init__()
        robot = robot_for_env(self.env)
        if robot.m != 2:
            raise TaskexpError("sample patterns are drawn for planar (m = 2) robots only")
        object.__setattr__(self, "q", _configuration("q", self.q, robot.n))
        check.number("norm", self.norm, high=MAX_NORM, positive=True)
        check.whole("samples", self.samples, 2, MAX_PATTERN_SAMPLES)
        check.whole("configs", self.configs, 1, MAX_PATTERN_SAMPLES)
        check.seed(self.seed)
        if self.norm_scaling not in NORM_SCALINGS:
            raise ConfigError("norm_scaling", f"must be one of {', '.join(NORM_SCALINGS)}, got {self.norm_scaling!r}")

    def draw(self) -> None:
        from taskexp.exploration.measure import robot_for_env
        from taskexp.reporting.plots import plot_sample_patterns

        robot = robot_for_env(self.env)
        reference = robot.sample_configurations(np.random.default_rng(self.seed), self.configs)
        configuration = robot.sample_configurations(np.random.default_rng(self.seed), 1)[0] if self.q is None \
            else np.array(self.q)
        plot_sample_patterns(robot, configuration, self.out, norm=self.norm, samples=self.samples, seed=self.seed,
                             norm_scaling=self.norm_scaling, reference=reference)


@dataclass(frozen=True)
class TracesRequest(FigureRequest):
    """End-effector traces of the kinematic random policy, one per NSR, from one start (Fig. 4.9).

    :param env: the environment whose robot is rolled out.
    :param nsrs: Null Space Reductions in percent, each in [0, 100].
    :param steps: control steps per trace, in [1, 10⁵] (default: the environment's horizon).
    :param std: joint-space standard deviation σ_old the NSR is relative to, in (0, 10³] rad/s.
    :param q: the start configuration (default: a draw of ``default_rng(seed)`` as in the environment: the
        full joint space of a planar robot, the central 80 % of TIAGo's).
    :param seed: seed of the start configuration and of the noise (the same for every NSR).
    """

    env: str = "planar-reach"
    nsrs: tuple[float, ...] = (0.0, 90.0)
    steps: int | None = None
    std: float = 1.0
    q: tuple[float, ...] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        from taskexp.envs import get_env_spec
        from taskexp.exploration.measure import robot_for_env

        super().__post_init__()
        spec = get_env_spec(self.env)
        object.__setattr__(self, "nsrs", check.numbers_in("nsr", self.nsrs, 0.0, 100.0))
        steps = spec.horizon if self.steps is None else self.steps
        object.__setattr__(self, "steps", check.whole("steps", steps, 1, MAX_TRACE_STEPS))
        object.__setattr__(self, "std", check.number("std", self.std, high=MAX_TRACE_STD, positive=True))
        object.__setattr__(self, "q", _configuration("q", self.q, robot_for_env(self.env).n))
        check.seed(self.seed)

    def draw(self) -> None:
        from taskexp.exploration.measure import robot_for_env
        from taskexp.reporting.traces import nsr_traces, plot_nsr_traces

        robot = robot_for_env(self.env)
        if self.q is None:
            fraction = 1.0 if robot.m == 2 else 0.8
            start = robot.sample_configurations(np.random.default_rng(self.seed), 1, fraction)[0]
        else:
            start = np.array(self.q)
        steps = cast(int, self.steps)  # (set in __post_init__)
        positions = nsr_traces(robot, start, self.nsrs, steps, self.seed, self.std)
        plot_nsr_traces(robot, start, positions, self.nsrs, self.out,
                        title=f"{self.env}: end-effector traces, {steps} steps, σ_old = {self.std:g}, seed {self.seed}")


@dataclass(frozen=True)
class ScenePictureRequest(FigureRequest):
    """A picture of a TIAGo scene, rendered headless (Figs. 4.4b and 5.1; with ``bias_inits``, Fig. 5.7).

    :param env: an environment with a 3-D scene.
    :param seed: seed of the episode (goal and start configuration) and of the random policy.
    :param trace: run ``policy`` for ``steps`` control steps first and draw the end-effector path.
    :param steps: control steps of the trace, in [1, 10⁵] (default: the environment's horizon; an episode
        ends at its horizon).
    :param policy: ``random`` (Gaussian, σ = 1 rad/s, clipped) or the path of a saved Stable-Baselines3 PPO
        model (needs ``trace``).
    :param bias_inits: TSB's initial bias distributions to draw instead of the goal, one panel each.
    :param width: image width in pixels, in [16, 4096].
    :param height: image height in pixels, in [16, 4096].
    :param physics: the physics engine of the trace (``None``: PyBullet; the picture is PyBullet's either way).
    """

    FORMATS: ClassVar[tuple[str, ...]] = ("png",)
    env: str = "tiago-shelf"
    seed: int = 0
    trace: bool = False
    steps: int | None = None
    policy: str = "random"
    bias_inits: tuple[str, ...] = ()
    width: int = 800
    height: int = 600
    physics: str | None = None

    def __post_init__(self) -> None:
        from taskexp.envs import ENVIRONMENTS, check_physics, get_env_spec
        from taskexp.methods.bias_init import bias_prior

        super().__post_init__()
        spec = get_env_spec(self.env)
        if not spec.scene:
            scenes = ", ".join(name for name, other in ENVIRONMENTS.items() if other.scene)
            raise TaskexpError(f"{self.env} has no 3-D scene to render; choose one of: {scenes} "
                               "(for planar traces use `taskexp plot traces`)")
        check.seed(self.seed)
        object.__setattr__(self, "physics", check_physics(self.env, self.physics))
        for side in ("width", "height"):
            check.whole(side, getattr(self, side), *PICTURE_SIDES)
        steps = spec.horizon if self.steps is None else self.steps
        object.__setattr__(self, "steps", check.whole("steps", steps, 1, MAX_TRACE_STEPS))
        if not self.trace and self.policy != "random":
            raise ConfigError("policy", "needs a trace (--trace)")
        names = tuple(dict.fromkeys(name.strip() for name in self.bias_inits))
        for name in names:
            bias_prior(self.env, name)
        object.__setattr__(self, "bias_inits", names)

    def draw(self) -> None:
        from taskexp.envs import get_env_spec
        from taskexp.envs.tiago.pictures import random_policy, saved_policy, scene_picture

        act = random_policy(self.seed) if self.policy == "random" else saved_policy(self.policy)
        steps = cast(int, self.steps) if self.trace else 0
        image, camera, positions = scene_picture(get_env_spec(self.env).gym_id, self.seed, self.width, self.height,
                                                 steps, act, show_goal=not self.bias_inits, physics=self.physics)
        if not self.bias_inits and self.trace:  # the path as a thick line with a legend over the picture
            from taskexp.reporting.ch5_figures import plot_scene_trace

            plot_scene_trace(image, camera, positions, self.out,
                             title=f"{self.env}: end-effector trace of the {self.policy} policy, seed {self.seed}",
                             label=f"end-effector trace, {'random' if self.policy == 'random' else 'saved'} policy")
            return
        if not self.bias_inits:
            _write_png(image, self.out)
            return
        from taskexp.methods.bias_init import bias_prior, goal_region
        from taskexp.reporting.ch5_figures import plot_bias_initialisation

        priors = [bias_prior(self.env, name) for name in self.bias_inits]
        plot_bias_initialisation(priors, goal_region(self.env), image, camera, self.out,
                                 title=f"{self.env}: initial bias distributions of TSB, centre and 2σ sphere (blue); "
                                       f"goal region (red)")


def _write_png(image: np.ndarray, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image

    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        matplotlib.image.imsave(out, image)
    except OSError as exc:
        raise TaskexpError(f"cannot write {out}: {exc.strerror or exc}") from None
