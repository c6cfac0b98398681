"""Figures of thesis chapter 5 about TSB's bias, from stored runs (the learning curves of Figs. 5.4 and 5.8
are :func:`taskexp.reporting.plots.plot_learning_curves`, shared by every environment).

* Figs. 5.5 and 5.6: :func:`stored_bias_row` (the ``bias`` row of one TSB run, format in
  ``docs/tsb.md``) and :func:`plot_bias`: goals against the learned bias means after training
  (:func:`draw_bias_positions`), and per world axis the bias mean and goal of every training
  episode over training (:func:`draw_bias_tracking`), side by side or alone.
* Fig. 5.7: :func:`plot_bias_initialisation`: the centre and the 2σ sphere of initial bias
  distributions drawn into a rendered scene (:func:`project_points` projects with the
  renderer's camera), with the goal region's outline.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.reporting.plots import pyplot, save_figure

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.methods.bias_init import BiasPrior, GoalRegion
    from taskexp.storage import Database

GOAL_COLOR, BIAS_COLOR = "tab:red", "tab:blue"
AXES = "xyz"
#: The panels of :func:`plot_bias`: Fig. 5.5 and Fig. 5.6.
BIAS_PANELS = ("positions", "tracking")


# ----------------------------------------------------------------------------- the learned bias
def stored_bias_row(db: Database, env: str, seed: int, bias_init: str = "well-informed",
                    steps: int | None = None, std: float | None = None) -> tuple[dict, list[str]]:
    """The ``bias`` row of the TSB run of ``env`` with ``seed`` and ``bias_init``, from the run group a
    report would show (:mod:`taskexp.reporting.runs`: most seeds, then most steps, then newest).

    :param steps: only runs of this many training steps.
    :param std: the run's initial Std, where runs of several are stored.
    :return: the row and the selection's notes on the choice of run group.
    """
    from taskexp.methods.bias_init import check_bias_init
    from taskexp.reporting.runs import load_selection

    check_bias_init(bias_init)
    selection = load_selection(db, env, steps=steps)
    runs = selection.runs[(selection.runs["method"] == "tsb") & (selection.runs["bias_init"] == bias_init)]
    if runs.empty:
        raise TaskexpError(f"no finished TSB ({bias_init}) run of {env}"
                           f"{'' if steps is None else f' with {steps:,} steps'}; run `taskexp train --env {env} "
                           f"--method tsb --bias-init {bias_init} --seed {seed}` first")
    if std is not None:
        runs = runs[np.isclose(runs["std"].to_numpy(dtype=float), std)]
    chosen = runs[runs["seed"] == seed]
    if chosen.empty:
        raise TaskexpError(f"no finished TSB ({bias_init}) run of {env} with seed {seed}"
                           f"{'' if std is None else f' and Std {std:g}'}; stored seeds: "
                           f"{', '.join(str(s) for s in sorted(set(runs['seed']))) or 'none'}")
    if len(chosen) > 1:
        raise TaskexpError(f"TSB ({bias_init}) runs of {env} with seed {seed} at Stds "
                           f"{', '.join(f'{s:g}' for s in sorted(chosen['std']))}; choose one with --std")
    job_id = int(chosen["job_id"].iloc[0])
    found = [result.data for job, result in db.latest_results("train", "bias", method="tsb", seed=seed)
             if job.id == job_id]  # (the job id decides: an arm's runs have env reach, their env id reach[...])
    if not found:
        raise TaskexpError(f"the TSB run of {env} with seed {seed} (job {job_id}) stored no bias row")
    return found[0], selection.notes


def final_bias_mean(bias: dict, contexts: np.ndarray) -> np.ndarray:
    """``μ(c) = x_prior + W (c − x_prior) + w₀`` of the trained bias policy (thesis §5.2.1), for contexts ``(B, m)``."""
    prior = np.asarray(bias["x_prior"], dtype=float)
    weight, offset = np.asarray(bias["final_weight"], dtype=float), np.asarray(bias["final_offset"], dtype=float)
    return prior + (np.asarray(contexts, dtype=float) - prior) @ weight.T + offset


def _bias_arrays(bias: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(step (U,), mean (U, E, m), goal (U, E, m))`` of a ``bias`` row."""
    if not bias.get("step"):
        raise TaskexpError("the bias row holds no updates")
    return (np.asarray(bias["step"], dtype=float), np.asarray(bias["mean"], dtype=float),
            np.asarray(bias["goal"], dtype=float))


def draw_bias_positions(figure, bias: dict, updates: int = 5) -> None:
    """Fig. 5.5 into ``figure``: the goals (red) of the last ``updates`` updates' training episodes and the learned
    bias mean ``μ(c)`` after training (blue, :func:`final_bias_mean`), a grey line joining each pair.

    Three task dimensions: a 3-D view and the three projections; two: the plane.
    """
    _, _, goals = _bias_arrays(bias)
    goal = goals[-updates:].reshape(-1, goals.shape[-1])
    mean = final_bias_mean(bias, goal)
    three_d = goal.shape[-1] == 3
    pairs = [(0, 1), (0, 2), (1, 2)] if three_d else [(0, 1)]
    panels = len(pairs) + three_d
    if three_d:
        ax3 = figure.add_subplot(1, panels, 1, projection="3d")
        for g, b in zip(goal, mean, strict=True):
            ax3.plot(*np.stack([g, b]).T, color="grey", lw=0.5, alpha=0.6)
        ax3.scatter(*goal.T, s=8, color=GOAL_COLOR, label="goal c")
        ax3.scatter(*mean.T, s=8, color=BIAS_COLOR, label="learned bias mean μ(c)")
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
    for k, (i, j) in enumerate(pairs):
        ax = figure.add_subplot(1, panels, k + 1 + three_d)
        ax.plot(np.stack([goal[:, i], mean[:, i]]), np.stack([goal[:, j], mean[:, j]]), color="grey", lw=0.5,
                alpha=0.6)
        ax.scatter(goal[:, i], goal[:, j], s=8, color=GOAL_COLOR, label="goal c")
        ax.scatter(mean[:, i], mean[:, j], s=8, color=BIAS_COLOR, label="learned bias mean μ(c)")
        ax.set_xlabel(f"{AXES[i]} [m]")
        ax.set_ylabel(f"{AXES[j]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    figure.axes[-panels].legend(fontsize=7)
    figure.suptitle(f"Goals and learned bias means after training: the goals of the last {min(updates, len(goals))} "
                    f"updates ({len(goal)} episodes)", fontsize=10)


def draw_bias_tracking(figure, bias: dict) -> None:
    """Fig. 5.6 into ``figure``: per world axis, the bias mean ``μ(c)`` (at the rollout's parameters) and the
    goal of every training episode against the environment step of its update (top row), and their
    offset ``μ(c) − c`` per episode with its median per update (bottom row)."""
    steps, mean, goal = _bias_arrays(bias)
    dims = goal.shape[-1]
    episode_steps = np.repeat(steps, goal.shape[1])
    axes = figure.subplots(2, dims, sharex=True, squeeze=False)
    for axis in range(dims):
        top, bottom = axes[0, axis], axes[1, axis]
        top.scatter(episode_steps, goal[..., axis].ravel(), s=3, color=GOAL_COLOR, alpha=0.4, label="goal c")
        top.scatter(episode_steps, mean[..., axis].ravel(), s=3, color=BIAS_COLOR, alpha=0.4, label="bias mean μ(c)")
        top.set_ylabel(f"{AXES[axis]} [m]")
        top.set_title(f"({'abc'[axis]}) {AXES[axis]} axis", fontsize=9)
        offset = mean[..., axis] - goal[..., axis]
        bottom.scatter(episode_steps, offset.ravel(), s=3, color="grey", alpha=0.3)
        bottom.plot(steps, np.median(offset, axis=1), color="k", lw=1, label="median per update")
        bottom.axhline(0.0, color=GOAL_COLOR, lw=0.8)
        bottom.set_ylabel(f"μ − c along {AXES[axis]} [m]")
        bottom.set_xlabel("environment steps")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, markerscale=3)
    axes[1, 0].legend(fontsize=7)
    figure.suptitle("Bias mean and goal of every training episode, per world axis", fontsize=10)


def plot_bias(bias: dict, out: str | Path, panels: Sequence[str] = BIAS_PANELS, updates: int = 5,
              title: str | None = None) -> None:
    """Figs. 5.5 (``positions``) and 5.6 (``tracking``) of one TSB run's ``bias`` row, one above the other.

    :param panels: which of :data:`BIAS_PANELS` to draw, in this order.
    :param updates: Fig. 5.5 shows the goals of this many last updates.
    """
    unknown = [panel for panel in panels if panel not in BIAS_PANELS]
    if unknown or not panels:
        raise TaskexpError(f"bias panels are {', '.join(BIAS_PANELS)}, got {', '.join(unknown) or 'none'}")
    dims = _bias_arrays(bias)[2].shape[-1]
    heights = {"positions": 4.2, "tracking": 5.8}
    plt = pyplot()
    fig = plt.figure(figsize=(4.4 * (dims + 1 if dims == 3 else 3), sum(heights[p] for p in panels)),
                     layout="constrained")
    figures = fig.subfigures(len(panels), 1, height_ratios=[heights[p] for p in panels], squeeze=False)[:, 0]
    for figure, panel in zip(figures, panels, strict=True):
        if panel == "positions":
            draw_bias_positions(figure, bias, updates)
        else:
            draw_bias_tracking(figure, bias)
    if title:
        fig.suptitle(title)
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
    """The 12 edges ``(2, 3)`` of the axis-aligned box ``[low, high]``."""
    corners = np.array([np.where(np.array(bits) == 1, high, low) for bits in np.ndindex(2, 2, 2)])
    for a in range(8):
        for b in range(a + 1, 8):
            if np.sum(np.abs(np.array(np.unravel_index(a, (2, 2, 2))) - np.unravel_index(b, (2, 2, 2)))) == 1:
                yield corners[[a, b]]


def plot_bias_initialisation(priors: Sequence[BiasPrior], region: GoalRegion, image: np.ndarray, camera: tuple,
                             out: str | Path, title: str | None = None) -> None:
    """Fig. 5.7: the centre and the 2σ sphere of each initial bias distribution drawn into a rendered scene,
    one panel per distribution, with the goal region's outline (its boxes' edges, or the silhouette of a
    ball region) in red.

    :param image: the scene, RGB ``(H, W, 3)`` (:func:`taskexp.envs.tiago.pictures.scene_picture`).
    :param camera: the camera the scene was rendered with, ``(eye, target, field of view)``.
    """
    if len(region.centre) != 3:
        raise TaskexpError("initial bias distributions are drawn into 3-D scenes only")
    height, width = image.shape[:2]
    plt = pyplot()
    fig, axes = plt.subplots(1, len(priors), figsize=(5.2 * len(priors), 5.2 * height / width + 0.6), squeeze=False)
    for ax, prior in zip(axes[0], priors, strict=True):
        ax.imshow(image)
        if region.boxes:
            for low, high in region.boxes:
                for edge in _box_edges(np.asarray(low), np.asarray(high)):
                    ax.plot(*project_points(edge, camera, width, height).T, color=GOAL_COLOR, lw=0.8)
        else:
            ax.plot(*_outline(project_points(sphere_points(region.centre, region.radius), camera, width, height)).T,
                    color=GOAL_COLOR, lw=0.8)
        outline = _outline(project_points(sphere_points(prior.centre, 2 * prior.sigma), camera, width, height))
        ax.fill(*outline.T, color=BIAS_COLOR, alpha=0.12, lw=0)
        ax.plot(*outline.T, color=BIAS_COLOR, lw=1.5)
        ax.plot(*project_points(prior.centre[None], camera, width, height)[0], "o", color=BIAS_COLOR, ms=5)
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.axis("off")
        ax.set_title(f"{prior.name}: centre ({', '.join(f'{v:.2f}' for v in prior.centre)}) m, "
                     f"2σ = {2 * prior.sigma:.3f} m", fontsize=8)
    fig.suptitle(title or "Initial bias distributions: centre and 2σ sphere (blue); goal region (red)", fontsize=10)
    save_figure(fig, out)


#: The end-effector trace drawn over a scene picture: a thick line in a colour that no part of the
#: scene has (TIAGo is grey and white, the shelf brown, the goal red), with a dark edge.
TRACE_COLOR = "#ff00ff"


def plot_scene_trace(image: np.ndarray, camera: tuple, positions: np.ndarray, out: str | Path,
                     title: str | None = None, label: str = "end-effector trace") -> None:
    """A scene picture with the end-effector path over it: a thick magenta line (:data:`TRACE_COLOR`),
    start and end marked, and a legend (the goal is the red ball of the picture)."""
    from matplotlib.lines import Line2D

    from taskexp.reporting.plots import pyplot, save_figure

    plt = pyplot()
    height, width = image.shape[:2]
    pixels = project_points(positions, camera, width, height)
    fig, ax = plt.subplots(figsize=(width / 100, height / 100))
    ax.imshow(image)
    ax.plot(pixels[:, 0], pixels[:, 1], "-", color="black", lw=4.5, alpha=0.6, solid_capstyle="round")
    ax.plot(pixels[:, 0], pixels[:, 1], "-", color=TRACE_COLOR, lw=2.5, solid_capstyle="round",
            label=f"{label} ({len(positions) - 1} steps)")
    ax.plot(*pixels[0], "o", ms=9, color="lime", mec="black", label="start")
    ax.plot(*pixels[-1], "X", ms=10, color=TRACE_COLOR, mec="black", label="end")
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], ls="", marker="o", ms=10, color="red", alpha=0.5, label="goal"))
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=9)
    save_figure(fig, out)
