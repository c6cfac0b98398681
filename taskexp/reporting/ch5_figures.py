"""Figures of thesis chapter 5 from stored runs: learning curves of PPO, RRL and TSB, the learned bias, its start.

* Fig. 5.4 / 5.8: :func:`train_curve_frame` (the per-update training-episode returns of the
  ``train_curve`` rows, one row per run and update) and :func:`plot_method_curves` (mean
  and 95 % Student-t band over seeds per method; ``until`` cuts, ``zoom`` adds Fig. 5.8's
  right panel of the first steps).
* Fig. 5.5: :func:`plot_bias_positions` (goals against the learned bias means of the last
  updates' training episodes, from a run's ``bias`` row).
* Fig. 5.6: :func:`plot_bias_tracking` (per world axis: bias mean and goal of every training
  episode over training, and their offset).
* Fig. 5.7: :func:`plot_bias_initialisation` (centre and 2σ sphere of initial bias
  distributions over the goal region, or drawn into a rendered scene with :func:`project_points`).

Learning curves here are the *training-episode* returns (``train_curve``: the stochastic
policy's own episodes, with TSB's sampled bias, free of extra steps; step 0 is the untrained
policy), the reading of the thesis' Fig. 5.4 y-axis in spec A12; the periodic evaluation
(``curve`` rows) is what ``taskexp plot curves`` shows for chapter 4.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.reporting.plots import pyplot, save_figure

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from taskexp.methods.bias_init import BiasPrior, GoalRegion
    from taskexp.storage import Database

#: Thesis Fig. 5.4 colours: RL (PPO) blue, RRL green, TSB red; Fig. 5.8's other initialisations after them.
CURVE_COLORS = {"PPO": "tab:blue", "RRL": "tab:green", "TSB, well-informed": "tab:red",
                "TSB, shifted": "tab:orange", "TSB, wide": "tab:purple"}
GOAL_COLOR, BIAS_COLOR = "tab:red", "tab:blue"
AXES = "xyz"
METRIC_LABELS = {"performance": "discounted return of the training episodes",
                 "mean_return": "return of the training episodes"}


# ----------------------------------------------------------------------------- learning curves
def run_label(config: dict) -> str:
    """The method's description of a stored run configuration (``PPO``, ``RRL``, ``TSB, shifted``, ...)."""
    from taskexp.methods import get_method

    method = get_method(config["method"])
    return method.describe({name: config.get(name) for name in method.options})


def train_curve_frame(db: Database, env: str, methods: Sequence[str] | None = None) -> pd.DataFrame:
    """The ``train_curve`` rows of ``env``'s finished runs in long form.

    :param methods: method names to keep (default: all).
    :return: one row per run and update: ``method, label, std, seed, step, mean_return,
        performance``; where runs of one label differ in Std, the label says ``, Std x``.
    """
    import pandas as pd

    records = []
    for job, result in db.latest_results("train", "train_curve"):
        config = job.config
        if config["env"] != env or (methods is not None and config["method"] not in methods):
            continue
        label, data = run_label(config), result.data
        for i, step in enumerate(data["step"]):
            records.append({"method": config["method"], "label": label, "std": config["std"], "seed": config["seed"],
                            "step": step, "mean_return": data["mean_return"][i], "performance": data["performance"][i]})
    frame = pd.DataFrame(records, columns=["method", "label", "std", "seed", "step", "mean_return", "performance"])
    several = frame.groupby("label")["std"].transform("nunique") > 1
    frame.loc[several, "label"] = [f"{label}, Std {std:g}" for label, std in
                                   zip(frame.label[several], frame["std"][several], strict=True)]
    return frame


def mean_curves(curves: pd.DataFrame, metric: str) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, int]]:
    """Per label: ``(steps, mean, 95 % half-width, seeds)`` over the seeds at each step (NaN band: one seed)."""
    from taskexp.stats import mean_and_ci95

    result = {}
    for label, group in curves.groupby("label", sort=False):
        points = [(step, *mean_and_ci95(at_step[metric].to_numpy(dtype=float)))
                  for step, at_step in group.groupby("step")]
        steps, means, bands = (np.array(column, dtype=float) for column in zip(*points, strict=True))
        result[str(label)] = (steps, means, bands, int(group.seed.nunique()))
    return result


def plot_method_curves(curves: pd.DataFrame, out: str | Path, metric: str = "performance", until: int | None = None,
                       zoom: int | None = None, title: str | None = None) -> None:
    """Fig. 5.4 (and 5.8 with ``zoom``): mean learning curve and 95 % band over seeds per method.

    :param curves: :func:`train_curve_frame` (columns ``label, seed, step`` and ``metric``).
    :param metric: ``performance`` (discounted return) or ``mean_return`` (undiscounted).
    :param until: draw only steps ``≤ until`` (Fig. 5.8 right: 300 000).
    :param zoom: add a second panel with the steps ``≤ zoom`` (Fig. 5.8: full and zoomed side by side).
    """
    if metric not in METRIC_LABELS:
        raise TaskexpError(f"unknown metric {metric!r}; choose one of: {', '.join(METRIC_LABELS)}")
    if until is not None:
        curves = curves[curves.step <= until]
    if curves.empty:
        raise TaskexpError("no training curves stored for this selection; run `taskexp sweep` or `taskexp train` first")
    summary = mean_curves(curves, metric)
    limits = [None] if zoom is None else [None, zoom]
    plt = pyplot()
    fig, axes = plt.subplots(1, len(limits), figsize=(6.5 * len(limits), 4.2), squeeze=False)
    for ax, limit in zip(axes[0], limits, strict=True):
        for label, (steps, means, bands, seeds) in summary.items():
            keep = steps <= limit if limit is not None else np.ones_like(steps, dtype=bool)
            band = np.nan_to_num(bands[keep])
            line, = ax.plot(steps[keep], means[keep], color=CURVE_COLORS.get(label), label=f"{label} [{seeds}]")
            ax.fill_between(steps[keep], means[keep] - band, means[keep] + band, color=line.get_color(), alpha=0.2)
        ax.set_xlabel("environment steps")
        ax.set_ylabel(METRIC_LABELS[metric])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        if limit is not None:
            ax.set_title(f"first {limit:,} steps", fontsize=9)
    fig.suptitle(title or "Learning curves (mean and 95 % CI over seeds; [n] = seeds)")
    save_figure(fig, out)


# ----------------------------------------------------------------------------- the learned bias
def load_bias_row(db: Database, env: str, seed: int, bias_init: str = "well-informed") -> dict:
    """The ``bias`` row of the newest finished TSB run of ``env`` with ``seed`` and ``bias_init``."""
    found = [result.data for job, result in db.latest_results("train", "bias")
             if job.config["env"] == env and job.config["seed"] == seed and job.config.get("bias_init") == bias_init]
    if not found:
        raise TaskexpError(f"no finished TSB run of {env} with seed {seed} and bias init {bias_init}; "
                           f"run `taskexp train --env {env} --method tsb --seed {seed}` first")
    return found[-1]


def final_bias_mean(bias: dict, contexts: np.ndarray) -> np.ndarray:
    """``μ(c) = x_prior + W (c − x_prior) + w₀`` of the trained bias policy, for contexts ``(B, m)``."""
    prior = np.asarray(bias["x_prior"], dtype=float)
    weight, offset = np.asarray(bias["final_weight"], dtype=float), np.asarray(bias["final_offset"], dtype=float)
    return prior + (np.asarray(contexts, dtype=float) - prior) @ weight.T + offset


def _bias_arrays(bias: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(step (U,), mean (U, E, m), goal (U, E, m))`` of a ``bias`` row."""
    if not bias.get("step"):
        raise TaskexpError("the bias row holds no updates")
    return (np.asarray(bias["step"], dtype=float), np.asarray(bias["mean"], dtype=float),
            np.asarray(bias["goal"], dtype=float))


def plot_bias_positions(bias: dict, out: str | Path, updates: int = 5, title: str | None = None) -> None:
    """Fig. 5.5: goals (red) and learned bias means ``μ(c)`` (blue) of the last ``updates`` updates' episodes.

    A grey line joins each goal to its bias mean. Three task dimensions: a 3-D view and the
    three projections; two: the plane.
    """
    _, mean, goal = _bias_arrays(bias)
    mean, goal = mean[-updates:].reshape(-1, mean.shape[-1]), goal[-updates:].reshape(-1, goal.shape[-1])
    plt = pyplot()
    three_d = goal.shape[-1] == 3
    pairs = [(0, 1), (0, 2), (1, 2)] if three_d else [(0, 1)]
    panels = len(pairs) + three_d
    fig = plt.figure(figsize=(4.2 * panels, 4.0))
    if three_d:
        ax3 = fig.add_subplot(1, panels, 1, projection="3d")
        for g, b in zip(goal, mean, strict=True):
            ax3.plot(*np.stack([g, b]).T, color="grey", lw=0.5, alpha=0.6)
        ax3.scatter(*goal.T, s=8, color=GOAL_COLOR, label="goal")
        ax3.scatter(*mean.T, s=8, color=BIAS_COLOR, label="bias mean μ(c)")
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
    for k, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(1, panels, k + 1 + three_d)
        ax.plot(np.stack([goal[:, i], mean[:, i]]), np.stack([goal[:, j], mean[:, j]]), color="grey", lw=0.5, alpha=0.6)
        ax.scatter(goal[:, i], goal[:, j], s=8, color=GOAL_COLOR, label="goal")
        ax.scatter(mean[:, i], mean[:, j], s=8, color=BIAS_COLOR, label="bias mean μ(c)")
        ax.set_xlabel(f"{AXES[i]} [m]")
        ax.set_ylabel(f"{AXES[j]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7)
    fig.suptitle(title or f"Goals and learned bias means, last {updates} updates ({len(goal)} episodes)")
    save_figure(fig, out)


def plot_bias_tracking(bias: dict, out: str | Path, title: str | None = None) -> None:
    """Fig. 5.6: per world axis, the bias mean ``μ(c)`` and the goal of every training episode over training.

    Top row: both coordinates against the environment step of the episode's update; bottom
    row: the offset ``μ(c) − c`` per episode with its median per update.
    """
    steps, mean, goal = _bias_arrays(bias)
    dims = goal.shape[-1]
    episode_steps = np.repeat(steps, goal.shape[1])
    plt = pyplot()
    fig, axes = plt.subplots(2, dims, figsize=(4.3 * dims, 5.6), sharex=True, squeeze=False)
    for axis in range(dims):
        top, bottom = axes[0, axis], axes[1, axis]
        top.scatter(episode_steps, goal[..., axis].ravel(), s=3, color=GOAL_COLOR, alpha=0.4, label="goal")
        top.scatter(episode_steps, mean[..., axis].ravel(), s=3, color=BIAS_COLOR, alpha=0.4, label="bias mean μ(c)")
        top.set_ylabel(f"{AXES[axis]} [m]")
        top.set_title(f"({'abc'[axis]}) {AXES[axis]} axis", fontsize=9)
        offset = mean[..., axis] - goal[..., axis]
        bottom.scatter(episode_steps, offset.ravel(), s=3, color="grey", alpha=0.3)
        bottom.plot(steps, np.median(offset, axis=1), color="k", lw=1, label="median per update")
        bottom.axhline(0.0, color=GOAL_COLOR, lw=0.8)
        bottom.set_ylabel(f"μ − goal along {AXES[axis]} [m]")
        bottom.set_xlabel("environment steps")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, markerscale=3)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle(title or "Bias mean and goal of every training episode")
    save_figure(fig, out)


# ----------------------------------------------------------------------------- initial bias distributions
def project_points(points: np.ndarray, camera: tuple, width: int, height: int,
                   near: float = 0.05, far: float = 10.0) -> np.ndarray:
    """Pixel coordinates ``(u, v)`` (u right, v down) of world points in an image of PyBullet's camera.

    :param points: world points, shape ``(N, 3)``.
    :param camera: ``(eye, target, vertical field of view in degrees)``, z up
        (:attr:`taskexp.envs.tiago.TiagoShelfEnv.camera`, as :meth:`render_image` uses it).
    :return: shape ``(N, 2)``.
    """
    import pybullet as pb

    eye, target, fov = camera
    view = np.array(pb.computeViewMatrix(list(eye), list(target), [0.0, 0.0, 1.0])).reshape(4, 4).T  # column-major
    projection = np.array(pb.computeProjectionMatrixFOV(fov, width / height, near, far)).reshape(4, 4).T
    homogeneous = np.concatenate([np.asarray(points, dtype=float), np.ones((len(points), 1))], axis=1)
    clip = homogeneous @ (projection @ view).T
    ndc = clip[:, :2] / clip[:, 3:4]
    return np.stack([(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height], axis=1)


def sphere_points(centre: np.ndarray, radius: float, count: int = 2000) -> np.ndarray:
    """``count`` points spread evenly over a sphere (Fibonacci lattice), shape ``(count, 3)``."""
    k = np.arange(count) + 0.5
    polar, azimuth = np.arccos(1 - 2 * k / count), np.pi * (1 + 5**0.5) * k
    unit = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)
    return np.asarray(centre, dtype=float) + radius * unit


def _outline(pixels: np.ndarray) -> np.ndarray:
    """Closed convex outline of a point set in the image (the silhouette of a projected sphere)."""
    from scipy.spatial import ConvexHull

    hull = pixels[ConvexHull(pixels).vertices]
    return np.vstack([hull, hull[:1]])


def _box_edges(low: np.ndarray, high: np.ndarray) -> Iterable[np.ndarray]:
    corners = np.array([np.where(np.array(bits) == 1, high, low) for bits in np.ndindex(2, 2, 2)])
    for a in range(8):
        for b in range(a + 1, 8):
            if np.sum(np.abs(np.array(np.unravel_index(a, (2, 2, 2))) - np.unravel_index(b, (2, 2, 2)))) == 1:
                yield corners[[a, b]]


def plot_bias_initialisation(priors: Sequence[BiasPrior], region: GoalRegion, out: str | Path,
                             image: np.ndarray | None = None, camera: tuple | None = None,
                             title: str | None = None) -> None:
    """Fig. 5.7: centre and 2σ sphere of each initial bias distribution, one panel per distribution.

    Without ``image``: over the goal region (its boxes in 3-D, or the goal disc in the
    plane). With a rendered scene ``image`` ``(H, W, 3)`` and its ``camera``: the centre and
    the silhouette of the 2σ sphere drawn into the picture (:func:`project_points`).
    """
    if image is not None and camera is None:
        raise TaskexpError("drawing into a scene image needs its camera (eye, target, field of view)")
    plt = pyplot()
    dims = len(region.centre)
    projection = "3d" if image is None and dims == 3 else None
    fig = plt.figure(figsize=(4.6 * len(priors), 4.2))
    for k, prior in enumerate(priors):
        ax = fig.add_subplot(1, len(priors), k + 1, projection=projection)
        label = f"{prior.name}: centre {np.round(prior.centre, 2).tolist()}, 2σ = {2 * prior.sigma:.3f}"
        if image is not None and camera is not None:
            height, width = image.shape[:2]
            ax.imshow(image)
            outline = _outline(project_points(sphere_points(prior.centre, 2 * prior.sigma), camera, width, height))
            centre = project_points(prior.centre[None], camera, width, height)[0]
            ax.plot(outline[:, 0], outline[:, 1], color=BIAS_COLOR, lw=1.5)
            ax.plot(*centre, "o", color=BIAS_COLOR, ms=5)
            ax.set_xlim(0, width)
            ax.set_ylim(height, 0)
            ax.axis("off")
        elif dims == 3:
            for low, high in region.boxes or ((region.low, region.high),):
                for edge in _box_edges(np.asarray(low), np.asarray(high)):
                    ax.plot(*edge.T, color=GOAL_COLOR, lw=0.8)
            surface = sphere_points(prior.centre, 2 * prior.sigma, 600)
            ax.scatter(*surface.T, s=1, color=BIAS_COLOR, alpha=0.3)
            ax.scatter(*prior.centre, s=25, color=BIAS_COLOR)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_zlabel("z [m]")
            ax.set_box_aspect((1, 1, 1))
        else:
            ax.add_patch(plt.Circle(tuple(region.centre), region.radius, color=GOAL_COLOR, fill=False,
                                    label="goal region"))
            ax.add_patch(plt.Circle(tuple(prior.centre), 2 * prior.sigma, color=BIAS_COLOR, fill=False, label="2σ"))
            ax.plot(*prior.centre, "o", color=BIAS_COLOR)
            reach = region.radius + 4 * prior.sigma
            ax.set_xlim(region.centre[0] - reach, region.centre[0] + reach)
            ax.set_ylim(region.centre[1] - reach, region.centre[1] + reach)
            ax.set_aspect("equal")
            ax.legend(fontsize=7)
        ax.set_title(label, fontsize=8)
    fig.suptitle(title or "Initial bias distributions: centre and 2σ")
    save_figure(fig, out)


def bias_initialisation_figure(env: str, inits: Sequence[str], out: str | Path, image: np.ndarray | None = None,
                               camera: tuple | None = None, **kwargs: Any) -> None:
    """:func:`plot_bias_initialisation` for the ``--bias-init`` values ``inits`` of ``env``."""
    from taskexp.methods.bias_init import bias_prior, goal_region

    plot_bias_initialisation([bias_prior(env, init) for init in inits], goal_region(env), out, image=image,
                             camera=camera, **kwargs)
