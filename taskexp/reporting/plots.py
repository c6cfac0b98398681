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


def _select(records: list[dict], scope: str, norm: float | None, norm_scaling: str = "mean") -> list[dict]:
    """Records of ``scope`` (at ``norm``, if given) whose norm scaling is ``norm_scaling`` or does
    not apply (joint, TAAS)."""
    return [r for r in records if r["scope"] == scope and (norm is None or np.isclose(r["norm"], norm))
            and r.get("norm_scaling") in (None, norm_scaling)]


def plot_entropy_vs_power(records: list[dict], out: str | Path, norm: float = 0.5, title: str | None = None,
                          norm_scaling: str = "mean") -> None:
    """Fig. 4.6: local entropy against the power p, with 95 % band, closed form and joint baseline.

    :param norm_scaling: draw the Jacobian methods measured with this norm scaling.
    """
    chosen = _select(records, "local", norm, norm_scaling)
    methods = sorted((r for r in chosen if r["method"] == "jacobian"), key=lambda r: r["power"])
    if not methods:
        raise TaskexpError(f"no stored local Jacobian-method measurements at E‖u‖² = {norm:g} with norm scaling "
                           f"{norm_scaling}; run `taskexp entropy --power ... --norm-scaling {norm_scaling}`")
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


def plot_entropy_vs_norm(records: list[dict], out: str | Path, title: str | None = None,
                         norm_scaling: str = "mean") -> None:
    """Fig. 4.5: local entropy against the realised RMS action norm, one line per method.

    :param norm_scaling: draw the Jacobian methods measured with this norm scaling.
    """
    chosen = _select(records, "local", None, norm_scaling)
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
    for ax, scope in zip(axes[0], scopes, strict=False):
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
                         powers=(-2.0, -1.0, 0.0, 1.0, 2.0), samples: int = 200, seed: int = 0,
                         norm_scaling: str = "mean", reference: np.ndarray | None = None) -> None:
    """Fig. 4.7: end-effector positions after one step of each sampling method at one configuration;
    grey lines are the principal axes of the manipulability ellipse.

    :param norm_scaling: ``per-config``: every method has ``E‖u‖² = norm`` at this configuration;
        ``mean``: σ_v of each Jacobian method is the one that gives ``E‖u‖² = norm`` on average over
        the ``reference`` configurations (as in Fig. 4.6), so the panels show what each method
        does at this configuration with that σ_v. Each panel's title gives its ``E‖u‖²`` here.
    :param reference: joint configurations ``(C, n)`` for ``mean`` scaling (default: ``q`` alone).
    """
    from taskexp.exploration.noise import JointSpaceNoise, TaskSpaceNoise

    if robot.m != 2:
        raise TaskexpError("sample patterns are drawn for planar (m = 2) robots only")
    plt = pyplot()
    rng = np.random.default_rng(seed)
    jacobian = robot.jacobian(q[None])
    reference_jacobian = robot.jacobian(q[None] if reference is None else reference)
    x0 = robot.fk(q)
    noises = [("joint space", JointSpaceNoise.for_mean_squared_norm(norm, robot.n))]
    noises += [(f"p = {p:g}", TaskSpaceNoise.for_mean_squared_norm(jacobian, p, norm, norm_scaling, reference_jacobian))
               for p in powers]
    clouds = []
    for _, noise in noises:
        actions = np.clip(noise.sample(jacobian, rng, samples)[0], -robot.action_limits, robot.action_limits)
        clouds.append(robot.fk(robot.step(q, actions)) - x0)
    fig, axes = plt.subplots(1, len(noises) + 1, figsize=(2.6 * (len(noises) + 1), 3.0))
    _draw_planar_arm(axes[0], robot, q)
    u_axes, s_axes, _ = np.linalg.svd(jacobian[0])
    span = max(1.5 * robot.control_dt * np.sqrt(norm) * s_axes.max(),
               1.1 * max(np.quantile(np.abs(x), 0.98) for x in clouds))
    for ax, (label, noise), x in zip(axes[1:], noises, clouds, strict=True):
        ax.scatter(x[:, 0], x[:, 1], s=4, color="tab:blue", alpha=0.6)
        for direction, value in zip(u_axes.T, s_axes, strict=True):
            half = direction * value * robot.control_dt * np.sqrt(norm / robot.n)
            ax.plot([-half[0], half[0]], [-half[1], half[1]], color="grey", lw=2)
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_aspect("equal")
        ax.set_title(f"{label}\nE‖u‖² = {float(noise.mean_squared_norm(jacobian)[0]):.2g}", fontsize=8)
        ax.tick_params(labelsize=6)
    how = ("exact at this configuration" if norm_scaling == "per-config"
           else f"on average over {len(reference_jacobian)} random configurations")
    fig.suptitle(f"Task-space sample patterns, E‖u‖² = {norm:g} {how}, {samples} samples", fontsize=10)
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


def plot_learning_curves(curves: pd.DataFrame, out: str | Path, metric: str = "mean_return",
                         title: str | None = None, ylabel: str | None = None) -> None:
    """Mean learning curve per cell with a 95 % Student-t band over seeds.

    :param curves: one row per curve point with columns ``cell`` (:class:`~taskexp.reporting.methods.Cell`),
        ``seed``, ``step`` and ``metric`` (:func:`taskexp.reporting.runs.selection_curves`).
    """
    from taskexp.reporting.runs import cell_order
    from taskexp.stats import mean_and_ci95

    if curves.empty or metric not in curves:
        raise TaskexpError("no learning curves stored for this selection; run `taskexp sweep` or `taskexp train` first")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for cell in sorted(set(curves["cell"]), key=cell_order):
        group = curves[curves["cell"] == cell]
        steps, means, bands = [], [], []
        for step, at_step in group.groupby("step"):
            mean, ci = mean_and_ci95(at_step[metric].to_numpy(dtype=float))
            steps.append(step)
            means.append(mean)
            bands.append(0.0 if np.isnan(ci) else ci)
        steps, means, bands = map(np.asarray, (steps, means, bands))
        line, = ax.plot(steps, means, label=f"{cell.label} [{group.seed.nunique()}]")
        ax.fill_between(steps, means - bands, means + bands, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel or {"mean_return": "mean return", "performance": "discounted return"}.get(metric, metric))
    ax.set_title(title or "Learning curves (mean and 95 % CI over seeds)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    save_figure(fig, out)


def plot_profiles(thresholds: np.ndarray, profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, int]],
                  out: str | Path, xlabel: str, title: str | None = None) -> None:
    """Performance profiles (Agarwal et al. 2021): the fraction of runs scoring above τ against τ, one
    line per column with its stratified-bootstrap 95 % band (:func:`taskexp.reporting.aggregates.profile_curves`)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for label, (profile, low, high, runs) in profiles.items():
        line, = ax.plot(thresholds, profile, label=f"{label} [{runs}]")
        if np.isfinite(low).all():
            ax.fill_between(thresholds, low, high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel(f"{xlabel} threshold τ")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or "Performance profiles (95 % stratified-bootstrap bands)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    save_figure(fig, out)
