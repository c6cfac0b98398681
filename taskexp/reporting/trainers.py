"""Do two trainers give the same results? (``taskexp report --table trainers``, ``taskexp plot trainers``)

The batched trainer (:mod:`taskexp.trainers.batched`) draws other random numbers than the
Stable-Baselines3 reference (:mod:`taskexp.trainers.sb3`), so single runs differ; their
*distributions* must not. For every cell (method, Std, NSR, bias initialisation) that has runs
of both trainers, each metric is compared with a two-sample test on the runs themselves:

* **performance, action norm**: Welch's t-test of equal means (:func:`taskexp.stats.welch`);
* **success**: Boschloo's exact test of equal success proportions (:func:`taskexp.stats.boschloo`).

Each comparison also gives the difference batched − SB3 with its 95 % interval
(:func:`taskexp.stats.welch_difference_ci95` for means, :func:`taskexp.stats.newcombe_difference_ci95`
for success, in percentage points): how large a difference the runs exclude, which a test that
does not reject cannot say.

A metric *differs* when the test rejects equality at α = 0.05, is *equivalent* only when two
one-sided tests (TOST) show the difference inside the margin of the thesis verdicts
(:func:`taskexp.reporting.verdicts.margin`, with the SB3 mean in place of the thesis value:
success ± 10 pp, performance ± 10 % of the task's best thesis performance, action norm ± 10 %)
and is *undecided* otherwise (with the smallest difference detectable at 80 % power); cells with
fewer than :data:`~taskexp.reporting.verdicts.MIN_SEEDS` runs of either trainer are *not judged*.
With k comparisons about 0.05·k rejections are expected by chance alone.
Each trainer's runs of a cell are one run group (:func:`taskexp.reporting.runs.select_runs`
with its ``trainer`` filter), so only runs of identical settings are pooled.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.render import Report
from taskexp.reporting.runs import Selection, load_runs, select_runs, selection_curves
from taskexp.reporting.verdicts import MIN_SEEDS, margin
from taskexp.stats import ALPHA, Difference, Equivalence, boschloo, mean_and_ci95, newcombe_difference_ci95, \
    newcombe_equivalence, welch, welch_difference_ci95, welch_equivalence
from taskexp.storage import Database

#: The reference trainer and the trainer under test.
TRAINERS = ("sb3", "batched")

METRICS = {"success": "success", "performance": "performance", "action-norm": "rms_action_norm"}
DIGITS = {"success": 2, "performance": 1, "action-norm": 2}
DIFFERENCE_FIELDS = ("estimate", "low", "high")  # of :class:`taskexp.stats.Difference`; CSV columns difference_*


def trainer_selections(databases: list[Database], env: str, mode: str = "stochastic", steps: int | None = None,
                       trainers: tuple[str, str] = TRAINERS) -> tuple[Selection, Selection, list[str]]:
    """The run groups of each trainer, from the runs of all ``databases`` together; notes on the choices."""
    frames = [load_runs(db, env, mode) for db in databases]
    runs = pd.concat([frame for frame in frames if not frame.empty] or frames, ignore_index=True)
    if runs.empty:
        raise TaskexpError(f"no finished training runs for {env} in {', '.join(db.url for db in databases)}")
    selections = [select_runs(runs, steps=steps, trainer=trainer) for trainer in trainers]
    notes = [note for selection in selections for note in selection.notes]
    return selections[0], selections[1], notes


THESIS_METRIC = {"success": "success", "performance": "performance", "action-norm": "action_norm"}


def _judge(table: str, a: np.ndarray, b: np.ndarray, env: str
           ) -> tuple[str | None, float | None, str, Equivalence | None]:
    if min(a.size, b.size) < MIN_SEEDS:
        return None, None, "not judged", None
    bound = margin(THESIS_METRIC[table], env, float(a.mean()))
    if table == "success":
        test = boschloo(int(a.sum()), a.size, int(b.sum()), b.size)
        same = newcombe_equivalence(int(a.sum()), a.size, int(b.sum()), b.size, bound)
    else:
        same = welch_equivalence(float(a.mean()), float(a.std(ddof=1)), a.size, float(b.mean()),
                                 float(b.std(ddof=1)), b.size, bound)
        if np.ptp(np.concatenate([a, b])) == 0:  # identical constant samples: no difference to detect
            return "welch", 1.0, "equivalent", same
        test = welch(a, b)
    verdict = "differs" if test.p_value < ALPHA else "equivalent" if same.holds else "undecided"
    return test.name, test.p_value, verdict, same


def _difference(table: str, a: np.ndarray, b: np.ndarray) -> Difference | None:
    """``b − a`` with its 95 % interval; ``None`` with fewer than two runs of a trainer."""
    if min(a.size, b.size) < 2:
        return None
    if table == "success":
        return newcombe_difference_ci95(int(a.sum()), a.size, int(b.sum()), b.size)
    return welch_difference_ci95(a, b)


def _difference_text(difference: Difference | None, table: str) -> str:
    if difference is None:
        return "–"
    scale, digits, unit = (100, 0, " pp") if table == "success" else (1, DIGITS[table], "")
    estimate, low, high = (scale * value for value in (difference.estimate, difference.low, difference.high))
    return f"{estimate:+.{digits}f}{unit} ({low:.{digits}f} … {high:.{digits}f})"


def _summary(values: np.ndarray, table: str) -> dict:
    if values.size == 0:
        return {"mean": None, "ci95": None, "n": 0}
    mean, ci95 = mean_and_ci95(values)
    return {"mean": mean, "ci95": None if np.isnan(ci95) else ci95, "n": int(values.size)}


def _cell_text(summary: dict, table: str) -> str:
    if summary["n"] == 0:
        return "–"
    if table == "success":
        return f"{100 * summary['mean']:.0f} % [{summary['n']}]"
    digits = DIGITS[table]
    interval = "" if summary["ci95"] is None else f" (± {summary['ci95']:.{digits}f})"
    return f"{summary['mean']:.{digits}f}{interval} [{summary['n']}]"


def trainer_report(databases: list[Database], env: str, mode: str = "stochastic", steps: int | None = None) -> Report:
    """One row per (cell, metric) that both trainers have runs of: each trainer's mean (95 % t-interval)
    [runs], the test, its p-value and the verdict (module docstring)."""
    reference, tested, notes = trainer_selections(databases, env, mode, steps)
    cells = [cell for cell in reference.cells if cell in set(tested.cells)]
    if not cells:
        raise TaskexpError(f"no cell of {env} has runs of both trainers ({' and '.join(TRAINERS)})")
    rows, csv_rows, records = [], [], []
    for cell in cells:
        for table, column in METRICS.items():
            a, b = reference.values(cell, column), tested.values(cell, column)
            statistic, p_value, verdict, same = _judge(table, a, b, env)
            ours, ref = _summary(b, table), _summary(a, table)
            difference = _difference(table, a, b)
            difference_record = None if difference is None else asdict(difference)
            mark = {"equivalent": "✓", "differs": "✗", "undecided": "?"}.get(verdict, "·")
            tost = {"margin": same.margin if same else None, "tost_p_value": same.p_value if same else None,
                    "detectable_difference": same.detectable if same else None}
            p_text = "–" if p_value is None else f"{p_value:.3f}"
            rows.append({"cell": cell.label, "metric": table, TRAINERS[0]: _cell_text(ref, table),
                         TRAINERS[1]: _cell_text(ours, table),
                         f"{TRAINERS[1]} − {TRAINERS[0]} (95 % CI)": _difference_text(difference, table),
                         "p-value": p_text, "": mark})
            csv_rows.append({"cell": cell.label, "metric": table, **{f"{TRAINERS[0]}_{k}": v for k, v in ref.items()},
                             **{f"{TRAINERS[1]}_{k}": v for k, v in ours.items()},
                             **{f"difference_{k}": (difference_record or {}).get(k) for k in DIFFERENCE_FIELDS},
                             "statistic": statistic, "p_value": p_value, "verdict": verdict, **tost})
            records.append({"table": f"trainers:{table}", "env": env, "method": cell.method, "std": cell.std,
                            "nsr": cell.nsr, "ours": ours, "reference": {"trainer": TRAINERS[0], **ref},
                            "thesis": None, "difference": difference_record, "statistic": statistic,
                            "p_value": p_value, "verdict": verdict, **tost})
    judged = [r for r in records if r["verdict"] != "not judged"]
    equivalent = sum(r["verdict"] == "equivalent" for r in judged)
    differ = sum(r["verdict"] == "differs" for r in judged)
    summary = (f"{equivalent} of {len(judged)} comparisons show the trainers equivalent within the margin (TOST at "
               f"α = {ALPHA:g}), {differ} differ, {len(judged) - equivalent - differ} undecided "
               f"({len(records) - len(judged)} not judged: fewer than {MIN_SEEDS} runs of a trainer); "
               "✓ equivalent (TOST; margins: success ± 10 pp, performance ± 10 % of the task's best thesis "
               "performance, action norm ± 10 % of sb3's mean), ✗ differs (difference test p-value < 0.05: Welch's "
               "t-test for means, Boschloo's exact test for success rates), ? undecided; differences batched − sb3 "
               "with 95 % intervals (Welch; Newcombe's hybrid score interval for success, in percentage points)")
    title = (f"{env}: {TRAINERS[1]} trainer against the {TRAINERS[0]} reference ({mode} evaluation; "
             "mean (± 95 % t-interval) [runs])")
    return Report(pd.DataFrame(rows), records, title, [summary, *notes], csv_frame=pd.DataFrame(csv_rows))


def plot_trainer_curves(databases: list[Database], env: str, out: str | Path, metric: str = "performance",
                        kind: str = "train_curve", steps: int | None = None) -> None:
    """Learning curves of both trainers overlaid, one panel per cell both have runs of
    (mean and 95 % Student-t band over seeds)."""
    from taskexp.reporting.plots import CURVE_METRICS, CURVE_SOURCES, mean_curves, pyplot, save_figure

    reference, tested, _ = trainer_selections(databases, env, steps=steps)
    cells = [cell for cell in reference.cells if cell in set(tested.cells)]
    if not cells:
        raise TaskexpError(f"no cell of {env} has runs of both trainers ({' and '.join(TRAINERS)})")
    plt = pyplot()
    fig, axes = plt.subplots(1, len(cells), figsize=(4.6 * len(cells), 3.6), squeeze=False, sharey=True)
    for ax, cell in zip(axes[0], cells, strict=True):
        for trainer, selection, color in ((TRAINERS[0], reference, "tab:blue"), (TRAINERS[1], tested, "tab:red")):
            one = Selection(selection.runs[selection.runs["cell"] == cell].reset_index(drop=True))
            points = pd.concat([selection_curves(db, one, kind) for db in databases], ignore_index=True)
            for curve in mean_curves(points, metric):
                ax.plot(curve.steps, curve.mean, color=color, label=f"{trainer} [{curve.seeds}]")
                ax.fill_between(curve.steps, curve.mean - curve.band, curve.mean + curve.band, color=color, alpha=0.2)
        ax.set_title(cell.label, fontsize=9)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, f"no {kind} points stored", transform=ax.transAxes, ha="center")
    axes[0][0].set_ylabel(f"{CURVE_METRICS.get(metric, metric)} ({CURVE_SOURCES.get(kind, kind)})")
    fig.suptitle(f"{env}: {TRAINERS[1]} vs. {TRAINERS[0]} trainer, mean and 95 % CI over seeds", fontsize=10)
    save_figure(fig, out)
