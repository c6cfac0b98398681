"""End-effector traces of the kinematic random policy for several NSR values (thesis Fig. 4.9).

From one start configuration, every trace follows ``q ← step(q, u)`` with TAAS noise of
power 0 and the given Null Space Reduction (:meth:`TaskSpaceNoise.null_space_reduction`,
eq. 4.5), re-drawn at the current Jacobian every step. Each NSR value uses a fresh
generator with the *same* seed, so the traces differ only through the NSR (thesis: "starting
from the same initial configuration using the same random seed"). The rollout is
kinematic (``robot.step``: action and joint limits, no collisions).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from taskexp.errors import ConfigError
from taskexp.exploration.noise import TaskSpaceNoise
from taskexp.reporting.plots import pyplot, save_figure
from taskexp.robots import Robot


def nsr_traces(robot: Robot, start: np.ndarray, nsrs: Sequence[float], steps: int, seed: int,
               std_old: float = 1.0) -> np.ndarray:
    """End-effector positions along one random-policy trajectory per NSR value.

    :param start: start configuration, shape ``(n,)``.
    :param nsrs: Null Space Reductions in percent.
    :param steps: control steps per trajectory.
    :param seed: seed of the noise, the same for every NSR value.
    :param std_old: joint-space standard deviation σ_old the NSR is relative to (eq. 4.5).
    :return: ``(len(nsrs), steps + 1, m)``, the start position first.
    """
    start = np.asarray(start, dtype=float)
    if start.shape != (robot.n,):
        raise ConfigError("start", f"needs {robot.n} joint angles, got {start.size}")
    if steps <= 0:
        raise ConfigError("steps", f"must be positive, got {steps}")
    traces = np.empty((len(nsrs), steps + 1, robot.m))
    for k, nsr in enumerate(nsrs):
        noise = TaskSpaceNoise.null_space_reduction(robot.n, robot.m, std_old, float(nsr))
        rng = np.random.default_rng(seed)
        q = start.copy()
        traces[k, 0] = robot.fk(q)
        for t in range(steps):
            action = noise.sample(robot.jacobian(q), rng, 1)[0]
            q = robot.step(q, action)
            traces[k, t + 1] = robot.fk(q)
    return traces


def arm_points(robot: Robot, q: np.ndarray) -> np.ndarray | None:
    """Joint origins and end-effector of the arm at ``q`` (for drawing: ``(points, m)``), if the robot tells them
    (:mod:`taskexp.reporting.episodes` draws the planar arm of every frame with it)."""
    if hasattr(robot, "frames"):
        frames = robot.frames(q)
        return np.vstack([frames.joint_positions, frames.ee_position[None]])
    if hasattr(robot, "joint_positions"):  # planar arm
        return robot.joint_positions(q)
    return None


def plot_nsr_traces(robot: Robot, start: np.ndarray, traces: np.ndarray, nsrs: Sequence[float], out: str | Path,
                    title: str | None = None) -> None:
    """Draw the traces of :func:`nsr_traces`: the x-y plane for a planar robot, the x-y (top)
    and x-z (side) projections for a spatial one, one colour per NSR, the arm at the start."""
    plt = pyplot()
    spatial = traces.shape[-1] == 3
    projections = [(0, 1, "x [m]", "y [m]", "top view (x-y)"), (0, 2, "x [m]", "z [m]", "side view (x-z)")] \
        if spatial else [(0, 1, "x", "y", None)]
    fig, axes = plt.subplots(1, len(projections), figsize=(5.2 * len(projections), 4.8), squeeze=False)
    arm = arm_points(robot, start)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(nsrs), 2)))
    for ax, (i, j, xlabel, ylabel, subtitle) in zip(axes[0], projections, strict=True):
        if arm is not None:
            ax.plot(arm[:, i], arm[:, j], "-o", color="0.35", lw=2.5, ms=4, zorder=3, label="arm at start")
        for trace, nsr, colour in zip(traces, nsrs, colours, strict=False):
            ax.plot(trace[:, i], trace[:, j], "-", color=colour, lw=1.0, alpha=0.9, label=f"NSR {nsr:g} %")
        ax.plot(traces[0, 0, i], traces[0, 0, j], "*", color="tab:red", ms=12, zorder=4, label="start")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        if subtitle:
            ax.set_title(subtitle, fontsize=10)
    axes[0][0].legend(fontsize=8, loc="best")
    fig.suptitle(title or "End-effector traces for different NSR (same start, same seed)")
    save_figure(fig, out)
