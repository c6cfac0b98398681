"""Figures drawn from stored measurements (matplotlib, Agg backend): thesis ch. 4 (entropy, sample
patterns, profiles) and the learning curves of every environment (ch. 5: Figs. 5.4 and 5.8)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import Cell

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
    from taskexp.exploration.noise import ActionNoise, JointSpaceNoise, TaskSpaceNoise

    if robot.m != 2:
        raise TaskexpError("sample patterns are drawn for planar (m = 2) robots only")
    plt = pyplot()
    rng = np.random.default_rng(seed)
    jacobian = robot.jacobian(q[None])
    reference_jacobian = robot.jacobian(q[None] if reference is None else reference)
    x0 = robot.fk(q)
    noises: list[tuple[str, ActionNoise]] = [("joint space", JointSpaceNoise.for_mean_squared_norm(norm, robot.n))]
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
    for index, (ax, (label, noise), x) in enumerate(zip(axes[1:], noises, clouds, strict=True)):
        ax.scatter(x[:, 0], x[:, 1], s=4, color="tab:blue", alpha=0.6,
                   label="end-effector displacement Δx after one step, one dot per sample" if index == 0 else None)
        for rank, (direction, value) in enumerate(zip(u_axes.T, s_axes, strict=True)):
            half = direction * value * robot.control_dt * np.sqrt(norm / robot.n)
            ax.plot([-half[0], half[0]], [-half[1], half[1]], color="grey", lw=2,
                    label=("cross: principal axes of the manipulability ellipse at this configuration "
                           "(directions uᵢ of J, lengths ∝ σᵢ)") if index == 0 and rank == 0 else None)
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_aspect("equal")
        ax.set_title(f"{label}\nE‖u‖² = {float(noise.mean_squared_norm(jacobian)[0]):.2g}", fontsize=8)
        ax.set_xlabel("Δx [m]", fontsize=7)
        ax.set_ylabel("Δy [m]" if index == 0 else "", fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0].set_xlabel("x [m]", fontsize=7)
    axes[0].set_ylabel("y [m]", fontsize=7)
    fig.legend(loc="lower center", ncol=2, fontsize=7, frameon=False, bbox_to_anchor=(0.5, -0.08))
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


#: Curve colours of thesis Fig. 5.4 ("TSB (red) and the baselines RL (blue) and RRL (green)"), keyed by
#: ``(method, bias_init)``; the other initialisations of Fig. 5.8 (colours not in the text) after them.
#: A key drawn by several curves (e.g. PPO at several Stds) takes colours of the default cycle instead.
CURVE_COLORS = {("ppo", None): "tab:blue", ("rrl", None): "tab:green", ("tsb", "well-informed"): "tab:red",
                ("tsb", "shifted"): "tab:orange", ("tsb", "wide"): "tab:purple"}

#: What each stored learning curve is (:data:`taskexp.reporting.runs.CURVE_KINDS`), for axis labels and captions.
CURVE_SOURCES = {"train_curve": "training episodes of every update",
                 "curve": "periodic evaluation, stochastic policy"}

#: Curve metrics and their axis names; ``train_curve`` rows store the first two.
CURVE_METRICS = {"performance": "discounted return", "mean_return": "undiscounted return",
                 "success": "success rate", "rms_action_norm": "RMS action norm"}


@dataclass(frozen=True)
class MeanCurve:
    """The mean learning curve of one cell over its seeds.

    :param steps: environment steps of the points, shape ``(T,)``.
    :param mean: mean over seeds at each step, shape ``(T,)``.
    :param band: half-width of the 95 % Student-t interval of that mean, shape ``(T,)``; NaN where one seed.
    :param seeds: number of seeds of the cell.
    """

    cell: Cell
    steps: np.ndarray
    mean: np.ndarray
    band: np.ndarray
    seeds: int


def mean_curves(curves: pd.DataFrame, metric: str) -> list[MeanCurve]:
    """Mean and 95 % Student-t half-width over seeds at every step, per cell (thesis spec A13), in cell order.

    :param curves: one row per curve point with columns ``cell``, ``seed``, ``step`` and ``metric``
        (:func:`taskexp.reporting.runs.selection_curves`).
    """
    from taskexp.reporting.runs import cell_order
    from taskexp.stats import mean_and_ci95

    result = []
    for cell in sorted(set(curves["cell"]), key=cell_order):
        group = curves[curves["cell"] == cell]
        points = [(step, *mean_and_ci95(at_step[metric].to_numpy(dtype=float)))
                  for step, at_step in group.groupby("step")]
        steps, means, bands = (np.array(column, dtype=float) for column in zip(*points, strict=True))
        result.append(MeanCurve(cell, steps, means, bands, int(group["seed"].nunique())))
    return result


def curve_labels(cells: list[Cell]) -> tuple[dict[Cell, str], str]:
    """Legend labels that leave out the Std or NSR all ``cells`` share, and those shared settings as text
    (``({TAAS, NSR 0 %: ..., }, "Std 1")``)."""
    shared = {name: values.pop() for name in ("std", "nsr")
              if len(values := {getattr(cell, name) for cell in cells}) == 1 and None not in values}
    labels = {cell: replace(cell, std=None if "std" in shared else cell.std).with_options(
                  **({"nsr": None} if "nsr" in shared else {})).label for cell in cells}
    texts = [f"Std {shared['std']:g}"] if "std" in shared else []
    texts += [f"NSR {shared['nsr']:g} %"] if "nsr" in shared else []
    return labels, ", ".join(texts)


def curve_colors(cells: list[Cell]) -> dict[Cell, str]:
    """:data:`CURVE_COLORS` where a ``(method, bias_init)`` is drawn once, else the next unused tab10 colour."""
    keys = [(cell.method, cell.bias_init) for cell in cells]
    colors = {cell: CURVE_COLORS[key] for cell, key in zip(cells, keys, strict=True)
              if key in CURVE_COLORS and keys.count(key) == 1}
    spare = iter([f"tab:{name}" for name in ("blue", "orange", "green", "red", "purple", "brown", "pink", "gray",
                                              "olive", "cyan") if f"tab:{name}" not in colors.values()])
    return {cell: colors.get(cell) or next(spare, "black") for cell in cells}


MAX_CURVES_PER_PANEL = 10
"""Most curves in one panel: the tab10 colours, and a legend that stays readable."""
MAX_PANELS = 8
"""Most panels (one per Std) in one learning-curve figure."""


def curve_panels(cells: list[Cell]) -> list[list[Cell]]:
    """The cells of each panel: all in one where at most :data:`MAX_CURVES_PER_PANEL`, else one panel per
    Std (descending); a one-line error naming the filters where that still does not fit."""
    if len(cells) <= MAX_CURVES_PER_PANEL:
        return [cells]
    stds = sorted({cell.std for cell in cells}, key=lambda std: -(std if std is not None else -np.inf))
    panels = [[cell for cell in cells if cell.std == std] for std in stds]
    if len(panels) > MAX_PANELS or max(map(len, panels)) > MAX_CURVES_PER_PANEL:
        raise TaskexpError(f"{len(cells)} cells ({len(stds)} Stds, up to {max(map(len, panels))} cells per Std) are "
                           f"too many for one figure (at most {MAX_CURVES_PER_PANEL} curves per panel, "
                           f"{MAX_PANELS} panels, one per Std); choose fewer with --std, --nsr or --method")
    return panels


def short_curves(summary: list[MeanCurve]) -> list[str]:
    """Warnings for curves too short to draw: a single point (the untrained policy at step 0)."""
    short = [curve for curve in summary if len(curve.steps) < 2]
    if not short:
        return []
    labels = ", ".join(curve.cell.label for curve in short[:6]) + (" ..." if len(short) > 6 else "")
    steps = sorted({float(curve.steps[0]) for curve in short if len(curve.steps)})
    return [f"warning: {len(short)} of {len(summary)} cells have a single curve point (step "
            f"{', '.join(f'{s:,.0f}' for s in steps)}): runs too short to draw a curve, drawn as dots: {labels}"]


def _draw_curves(ax, summary: list[MeanCurve], limit: int | None) -> None:
    """One panel: each curve's mean and 95 % band at steps ``≤ limit``, with the legend."""
    labels, shared = curve_labels([curve.cell for curve in summary])
    colors = curve_colors([curve.cell for curve in summary])
    for curve in summary:
        keep = curve.steps <= (np.inf if limit is None else limit)
        steps, mean, band = curve.steps[keep], curve.mean[keep], np.nan_to_num(curve.band[keep])
        ax.plot(steps, mean, "o-" if len(steps) < 2 else "-", ms=4, color=colors[curve.cell],  # one point: a dot
                label=f"{labels[curve.cell]} [{curve.seeds}]")
        ax.fill_between(steps, mean - band, mean + band, color=colors[curve.cell], alpha=0.2, lw=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, title=shared or None, title_fontsize=7)


def plot_learning_curves(curves: pd.DataFrame, out: str | Path, metric: str = "performance",
                         source: str = "train_curve", until: int | None = None, zoom: int | None = None,
                         subject: str | None = None) -> list[str]:
    """Mean learning curve per cell with its 95 % Student-t band over seeds (thesis Fig. 5.4; with ``zoom``, Fig. 5.8).

    More than :data:`MAX_CURVES_PER_PANEL` cells are drawn one panel (row) per Std
    (:func:`curve_panels`); a selection that does not fit that either is refused.

    :param curves: one row per curve point with columns ``cell`` (:class:`~taskexp.reporting.methods.Cell`),
        ``seed``, ``step`` and ``metric`` (:func:`taskexp.reporting.runs.selection_curves`).
    :param metric: a key of :data:`CURVE_METRICS`.
    :param source: the stored curve the points come from (``train_curve`` or ``curve``), named on the y-axis.
    :param until: use only the points at steps ``≤ until`` (Fig. 5.8 right: 300 000).
    :param zoom: add a right panel with the same curves at steps ``≤ zoom`` (Fig. 5.8: full and zoomed).
    :param subject: what the curves are of (e.g. the environment), at the start of the title.
    :return: warnings for the user (curves too short to draw, :func:`short_curves`).
    """
    if metric not in CURVE_METRICS:
        raise TaskexpError(f"unknown curve metric {metric!r}; choose one of: {', '.join(CURVE_METRICS)}")
    if curves.empty:
        raise TaskexpError("no learning curves stored for this selection; run `taskexp sweep` or `taskexp train` first")
    if metric not in curves or curves[metric].isna().all():
        raise TaskexpError(f"the selected {source} rows store no {metric}")
    if until is not None:
        curves = curves[curves["step"] <= until]
        if curves.empty:
            raise TaskexpError(f"no learning-curve points at or before step {until:,}")
    summary = mean_curves(curves, metric)
    by_cell = {curve.cell: curve for curve in summary}
    panels = curve_panels([curve.cell for curve in summary])
    limits = [None] if zoom is None else [None, zoom]
    plt = pyplot()
    fig, axes = plt.subplots(len(panels), len(limits), figsize=(6.8 * len(limits), 4.6 if len(panels) == 1 else 3.4
                                                                 * len(panels)),
                             squeeze=False, layout="constrained", sharex="col" if len(panels) > 1 else "none")
    for row, cells in enumerate(panels):
        for ax, limit in zip(axes[row], limits, strict=True):
            _draw_curves(ax, [by_cell[cell] for cell in cells], limit)
            if row == len(panels) - 1:
                ax.set_xlabel("environment steps")
            ax.set_ylabel(f"{CURVE_METRICS[metric]} ({CURVE_SOURCES.get(source, source)})", fontsize=8 if
                          len(panels) > 1 else None)
            if limit is not None and row == 0:
                ax.set_title(f"first {limit:,} steps", fontsize=9)
    caption = f"mean learning curves, {CURVE_SOURCES.get(source, source)}"
    fig.suptitle(f"{subject + ': ' if subject else ''}{caption}\n95 % Student-t confidence bands over seeds; "
                 f"[n] = seeds", fontsize=10)
    save_figure(fig, out)
    return short_curves(summary)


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
