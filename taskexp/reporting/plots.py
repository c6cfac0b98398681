"""Figures of thesis ch. 4 drawn from stored measurements (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from taskexp.errors import TaskexpError

if TYPE_CHECKING:
    import pandas as pd


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out: str | Path) -> None:
    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=130, bbox_inches="tight")
    except (OSError, ValueError) as exc:
        raise TaskexpError(f"cannot write {out}: {exc}") from None
    finally:
        pyplot().close(fig)


def _select(records: list[dict], scope: str, norm: float | None) -> list[dict]:
    return [r for r in records if r["scope"] == scope and (norm is None or np.isclose(r["norm"], norm))]


def plot_entropy_vs_power(records: list[dict], out: str | Path, norm: float = 0.5, title: str | None = None) -> None:
    """Fig. 4.6: local entropy against the power p, with 95 % band, closed form and joint baseline."""
    chosen = _select(records, "local", norm)
    methods = sorted((r for r in chosen if r["method"] == "jacobian"), key=lambda r: r["power"])
    if not methods:
        raise TaskexpError(f"no stored local Jacobian-method measurements at E‖u‖² = {norm:g}; run `taskexp entropy --power ...`")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    p = np.array([r["power"] for r in methods])
    h = np.array([r["entropy"] for r in methods])
    ci = np.array([r["ci95"] for r in methods])
    ax.plot(p, h, "o-", color="tab:green", label="Jacobian method of power p")
    ax.fill_between(p, h - ci, h + ci, color="tab:green", alpha=0.25, label="95 % CI")
    ax.plot(p, [r["analytic"] for r in methods], "--", color="tab:green", alpha=0.7, label="closed form (linearised)")
    for joint in (r for r in chosen if r["method"] == "joint"):
        ax.axhline(joint["entropy"], color="tab:blue", label="joint-space sampling")
        ax.axhspan(joint["entropy"] - joint["ci95"], joint["entropy"] + joint["ci95"], color="tab:blue", alpha=0.15)
        break
    ax.set_xlabel("power p")
    ax.set_ylabel("local task-space entropy [nats]")
    ax.set_title(title or f"Local entropy vs. power (E‖u‖² = {norm:g})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, out)


def plot_entropy_vs_norm(records: list[dict], out: str | Path, title: str | None = None) -> None:
    """Fig. 4.5: local entropy against the realised RMS action norm, one line per method."""
    chosen = _select(records, "local", None)
    groups: dict[str, list[dict]] = {}
    for r in chosen:
        if r["method"] in ("joint", "jacobian"):
            label = "joint space" if r["method"] == "joint" else f"p = {r['power']:g}"
            groups.setdefault(label, []).append(r)
    groups = {label: rows for label, rows in groups.items() if len(rows) >= 2}  # a curve needs two norms
    if not groups:
        raise TaskexpError("need local measurements at two or more norms; run `taskexp entropy --norm 0.1..2:0.1 ...`")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, rows in groups.items():
        rows = sorted(rows, key=lambda r: r["rms_action_norm"])
        x = np.array([r["rms_action_norm"] for r in rows])
        h = np.array([r["entropy"] for r in rows])
        ci = np.array([r["ci95"] for r in rows])
        line, = ax.plot(x, h, "-", label=label)
        ax.fill_between(x, h - ci, h + ci, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("root mean squared action norm")
    ax.set_ylabel("local task-space entropy [nats]")
    ax.set_title(title or "Local entropy vs. action norm")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, out)


def plot_entropy_vs_nsr(records: list[dict], out: str | Path, title: str | None = None) -> None:
    """Fig. 4.8: entropy against Null Space Reduction, local and global panels."""
    plt = pyplot()
    scopes = [s for s in ("local", "global") if any(r["method"] == "taas" and r["scope"] == s for r in records)]
    if not scopes:
        raise TaskexpError("no stored NSR measurements; run `taskexp entropy --nsr 0,50,90,99.9,100`")
    fig, axes = plt.subplots(1, len(scopes), figsize=(5 * len(scopes), 3.8), squeeze=False)
    for ax, scope in zip(axes[0], scopes):
        rows = sorted((r for r in records if r["method"] == "taas" and r["scope"] == scope), key=lambda r: r["nsr"])
        x = np.arange(len(rows))
        h = np.array([r["entropy"] for r in rows])
        ax.errorbar(x, h, yerr=[r["ci95"] for r in rows], fmt="o-", capsize=3)
        ax.set_xticks(x, [f"{r['nsr']:g} %" for r in rows])
        ax.set_xlabel("null space reduction")
        ax.set_ylabel(f"{scope} task-space entropy [nats]")
        ax.set_title(f"{scope.capitalize()} exploration")
        ax.grid(alpha=0.3)
    fig.suptitle(title or "Entropy vs. NSR")
    save_figure(fig, out)


def plot_sample_patterns(robot, q: np.ndarray, out: str | Path, norm: float = 0.5,
                         powers=(-2.0, -1.0, 0.0, 1.0, 2.0), samples: int = 200, seed: int = 0) -> None:
    """Fig. 4.7: end-effector positions after one step of each sampling method at one configuration,
    all with ``E‖u‖² = norm``; grey lines are the principal axes of the manipulability ellipse."""
    from taskexp.exploration.noise import JointSpaceNoise, TaskSpaceNoise

    if robot.m != 2:
        raise TaskexpError("sample patterns are drawn for planar (m = 2) robots only")
    plt = pyplot()
    rng = np.random.default_rng(seed)
    jacobian = robot.jacobian(q[None])
    x0 = robot.fk(q)
    noises = [("joint space", JointSpaceNoise.for_mean_squared_norm(norm, robot.n))]
    noises += [(f"p = {p:g}", TaskSpaceNoise.for_mean_squared_norm(jacobian, p, norm)) for p in powers]
    fig, axes = plt.subplots(1, len(noises) + 1, figsize=(2.6 * (len(noises) + 1), 2.9))
    _draw_planar_arm(axes[0], robot, q)
    u_axes, s_axes, _ = np.linalg.svd(jacobian[0])
    span = 1.5 * robot.control_dt * np.sqrt(norm) * s_axes.max()
    for ax, (label, noise) in zip(axes[1:], noises):
        actions = np.clip(noise.sample(jacobian, rng, samples)[0], -robot.action_limits, robot.action_limits)
        x = robot.fk(robot.step(q, actions))
        ax.scatter(x[:, 0] - x0[0], x[:, 1] - x0[1], s=4, color="tab:blue", alpha=0.6)
        for direction, value in zip(u_axes.T, s_axes):
            half = direction * value * robot.control_dt * np.sqrt(norm / robot.n)
            ax.plot([-half[0], half[0]], [-half[1], half[1]], color="grey", lw=2)
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"Task-space sample patterns, E‖u‖² = {norm:g}, {samples} samples", fontsize=10)
    save_figure(fig, out)


def _draw_planar_arm(ax, robot, q: np.ndarray) -> None:
    joints = robot.joint_positions(q)
    ax.plot(joints[:, 0], joints[:, 1], "o-", color="k", lw=2, ms=4)
    reach = robot.reach
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_title("configuration", fontsize=9)
    ax.tick_params(labelsize=6)


def plot_learning_curves(curves: "pd.DataFrame", out: str | Path, metric: str = "mean_return",
                         title: str | None = None) -> None:
    """Mean learning curve per (method, Std, NSR) with a 95 % Student-t band over seeds.

    :param curves: one row per curve point with columns method, std, nsr, seed, step and ``metric``.
    """
    from taskexp.exploration.gaussian import mean_and_ci95

    if curves.empty:
        raise TaskexpError("no learning curves stored for this selection; run `taskexp sweep` or `taskexp train` first")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (method, std, nsr), group in curves.groupby(["method", "std", "nsr"], dropna=False, sort=True):
        steps, means, bands = [], [], []
        for step, at_step in group.groupby("step"):
            mean, ci = mean_and_ci95(at_step[metric].to_numpy(dtype=float))
            steps.append(step)
            means.append(mean)
            bands.append(0.0 if np.isnan(ci) else ci)
        steps, means, bands = map(np.asarray, (steps, means, bands))
        seeds = group.seed.nunique()
        label = f"PPO, Std {std:g}" if method == "ppo" else f"TAAS, Std {std:g}, NSR {nsr:g} %"
        line, = ax.plot(steps, means, label=f"{label} [{seeds}]")
        ax.fill_between(steps, means - bands, means + bands, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel({"mean_return": "mean return (stochastic policy)",
                   "performance": "discounted return (stochastic policy)"}.get(metric, metric))
    ax.set_title(title or "Learning curves (mean and 95 % CI over seeds)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    save_figure(fig, out)
