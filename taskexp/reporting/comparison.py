"""Do two kinds of runs give the same results? One comparison by a run-configuration field, two tables:

* ``taskexp report --table trainers`` / ``taskexp plot trainers`` (:data:`TRAINERS`): the batched
  trainer (:mod:`taskexp.trainers.batched`) against the Stable-Baselines3 reference
  (:mod:`taskexp.trainers.sb3`), field ``trainer``;
* ``taskexp report --table physics`` / ``taskexp plot physics`` (:data:`PHYSICS`, issue 17): the
  MuJoCo backend against PyBullet, field ``physics`` (PyBullet runs store none: ``None``).

The two sides draw other random numbers (another trainer) or step other physics, so single runs
differ; their *distributions* must not. For every cell (method, Std, NSR, bias initialisation) that
has runs of both sides, each metric is compared with a two-sample test on the runs themselves:

* **performance, action norm**: Welch's t-test of equal means (:func:`taskexp.stats.welch`);
* **success**: Boschloo's exact test of equal success proportions (:func:`taskexp.stats.boschloo`).

Each comparison also gives the difference tested − reference with its 95 % interval
(:func:`taskexp.stats.welch_difference_ci95` for means, :func:`taskexp.stats.newcombe_difference_ci95`
for success, in percentage points): how large a difference the runs exclude, which a test that
does not reject cannot say.

A metric *differs* when the test rejects equality at α = 0.05, is *equivalent* only when two
one-sided tests (TOST) show the difference inside the margin of the thesis verdicts
(:func:`taskexp.reporting.verdicts.margin`, with the reference's mean in place of the thesis value:
success ± 10 pp, performance ± 10 % of the task's best thesis performance, action norm ± 10 %)
and is *undecided* otherwise (with the smallest difference detectable at 80 % power); cells with
fewer than :data:`~taskexp.reporting.verdicts.MIN_SEEDS` runs of either side are *not judged*.
With k comparisons about 0.05·k rejections are expected by chance alone.

**Paired** (``--paired``): a seed is one trial, the same goal, start and initial network on both sides
(the reaching tasks draw them from the seed), so the two sides' runs of a seed are a matched pair, and
where the trial decides much of the outcome (some goals are hard) a paired comparison removes that
variance. Only the seeds both sides ran count; performance and action norm are compared by the per-seed
differences ``b_s − a_s`` (paired t-test, its 95 % interval and TOST, :func:`taskexp.stats.paired_t`),
success by McNemar's exact test and Tango's score interval (and its TOST). The verdict
rule and the margins are the unpaired ones. The pairing is valid whether or not the outcomes correlate;
it gains power only where they do.
Each side's runs of a cell are one run group (:func:`taskexp.reporting.runs.select_runs`), so only
runs of identical settings are pooled. Where the field is also a cell coordinate (``physics``:
:attr:`~taskexp.reporting.methods.Cell.physics`), the two sides' cells are paired with it ignored.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import Cell
from taskexp.reporting.render import Report
from taskexp.reporting.runs import Selection, load_runs, select_runs, selection_curves
from taskexp.reporting.verdicts import MIN_SEEDS, margin
from taskexp.stats import ALPHA, Difference, Equivalence, boschloo, mcnemar_exact, mean_and_ci95, \
    newcombe_difference_ci95, newcombe_equivalence, paired_difference_ci95, paired_equivalence, paired_t, \
    tango_difference_ci95, tango_equivalence, welch, welch_difference_ci95, welch_equivalence
from taskexp.storage import Database

METRICS = {"success": "success", "performance": "performance", "action-norm": "rms_action_norm"}
DIGITS = {"success": 2, "performance": 1, "action-norm": 2}
DIFFERENCE_FIELDS = ("estimate", "low", "high")  # of :class:`taskexp.stats.Difference`; CSV columns difference_*
THESIS_METRIC = {"success": "success", "performance": "performance", "action-norm": "action_norm"}
_CELL_FIELDS = frozenset(f.name for f in fields(Cell))


@dataclass(frozen=True)
class Comparison:
    """Runs of one value of a run-configuration ``field`` (the reference) against another's (under test)."""

    #: The table's name (``--table``, ``plot``'s sub-command) and its records' ``table`` prefix.
    table: str
    #: The run-configuration key that tells the sides apart (as :func:`~taskexp.reporting.runs.normalised_config`
    #: fills it in).
    field: str
    #: The field's stored values: reference, then under test (``None``: the key is absent).
    values: tuple[str | None, str | None]
    #: Their names in tables and figures: reference, then under test.
    names: tuple[str, str]
    #: What a side is (``trainer``, ``engine``).
    noun: str
    #: The ``taskexp sweep`` option that makes each side's runs (empty: the default).
    flags: tuple[str, str]

    def side(self, runs: pd.DataFrame, which: int) -> pd.DataFrame:
        """The runs of the reference (``which`` 0) or of the side under test (1)."""
        value = self.values[which]
        return runs[np.array([config.get(self.field) == value for config in runs["config"]], dtype=bool)]

    def pair_key(self, cell: Cell) -> Cell:
        """The cell with the compared field ignored: the two sides' cells with equal keys are paired."""
        cleared: dict[str, Any] = {self.field: None}
        return replace(cell, **cleared) if self.field in _CELL_FIELDS else cell

    @property
    def nouns(self) -> str:
        return f"{self.noun}s"

    @property
    def a_noun(self) -> str:
        return f"{'an' if self.noun[0] in 'aeiou' else 'a'} {self.noun}"


TRAINERS = Comparison("trainers", "trainer", ("sb3", "batched"), ("sb3", "batched"), "trainer",
                      ("--trainer sb3", "--trainer batched"))
PHYSICS = Comparison("physics", "physics", (None, "mujoco"), ("pybullet", "mujoco"), "engine",
                     ("", "--physics mujoco"))
COMPARISONS = {comparison.table: comparison for comparison in (TRAINERS, PHYSICS)}


@dataclass
class Pairing:
    """Each side's run groups and the cells both have, paired (:meth:`Comparison.pair_key`)."""

    reference: Selection
    tested: Selection
    #: ``(reference cell, tested cell)`` in the reference's cell order.
    pairs: list[tuple[Cell, Cell]]
    notes: list[str]


def comparison_selections(comparison: Comparison, databases: list[Database], env: str, mode: str = "stochastic",
                          steps: int | None = None, **filters) -> Pairing:
    """The run groups of each side, from the runs of all ``databases`` together (``filters``: further
    :func:`select_runs` filters); a one-line error where a side has no runs or no cell has both."""
    frames = [load_runs(db, env, mode) for db in databases]
    runs = pd.concat([frame for frame in frames if not frame.empty] or frames, ignore_index=True)
    where = ", ".join(db.url for db in databases)
    if runs.empty:
        raise TaskexpError(f"no finished training runs for {env} in {where}")
    selections = []
    for which in (0, 1):
        side = comparison.side(runs, which)
        if side.empty:
            flag = comparison.flags[which]
            raise TaskexpError(f"no {comparison.names[which]} runs of {env} in {where}: --table {comparison.table} "
                               f"compares {' with '.join(comparison.names)} (runs: `taskexp sweep --env {env} ..."
                               f"{' ' + flag if flag else ''}`)")
        selections.append(select_runs(side, steps=steps, **filters))
    reference, tested = selections
    tested_cells = {comparison.pair_key(cell): cell for cell in tested.cells}
    pairs = [(cell, tested_cells[comparison.pair_key(cell)]) for cell in reference.cells
             if comparison.pair_key(cell) in tested_cells]
    if not pairs:
        raise TaskexpError(f"no cell of {env} has runs of both {comparison.nouns} ({' and '.join(comparison.names)})")
    notes = [note for selection in selections for note in selection.notes]
    return Pairing(reference, tested, pairs, notes)


def _judge(table: str, a: np.ndarray, b: np.ndarray, env: str, paired: bool = False
           ) -> tuple[str | None, float | None, str, Equivalence | None]:
    if min(a.size, b.size) < MIN_SEEDS:
        return None, None, "not judged", None
    bound = margin(THESIS_METRIC[table], env, float(a.mean()))
    if table == "success" and paired:
        counts = _paired_counts(a, b)
        test, same = mcnemar_exact(counts[1], counts[2]), tango_equivalence(*counts, bound)
    elif table == "success":
        test = boschloo(int(a.sum()), a.size, int(b.sum()), b.size)
        same = newcombe_equivalence(int(a.sum()), a.size, int(b.sum()), b.size, bound)
    elif paired:
        test, same = paired_t(b - a), paired_equivalence(b - a, bound)
    else:
        same = welch_equivalence(float(a.mean()), float(a.std(ddof=1)), a.size, float(b.mean()),
                                 float(b.std(ddof=1)), b.size, bound)
        if np.ptp(np.concatenate([a, b])) == 0:  # identical constant samples: no difference to detect
            return "welch", 1.0, "equivalent", same
        test = welch(a, b)
    verdict = "differs" if test.p_value < ALPHA else "equivalent" if same.holds else "undecided"
    return test.name, test.p_value, verdict, same


def _paired_counts(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int]:
    """The 2 × 2 table of paired successes: (both, reference only, tested only, neither)."""
    a, b = a.astype(bool), b.astype(bool)
    return int((a & b).sum()), int((a & ~b).sum()), int((~a & b).sum()), int((~a & ~b).sum())


def _difference(table: str, a: np.ndarray, b: np.ndarray, paired: bool = False) -> Difference | None:
    """``b − a`` with its 95 % interval; ``None`` with fewer than two runs of a side."""
    if min(a.size, b.size) < 2:
        return None
    if table == "success":
        if paired:
            return tango_difference_ci95(*_paired_counts(a, b))
        return newcombe_difference_ci95(int(a.sum()), a.size, int(b.sum()), b.size)
    return paired_difference_ci95(b - a) if paired else welch_difference_ci95(a, b)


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


def _rows(comparison: Comparison, cell: Cell, table: str, a: np.ndarray, b: np.ndarray, env: str,
          paired: bool = False) -> tuple[dict, dict, dict]:
    """The display row, the CSV row and the JSON record of one (cell, metric); ``paired``: ``a[i]`` and ``b[i]``
    are runs of the same seed."""
    reference_name, tested_name = comparison.names
    statistic, p_value, verdict, same = _judge(table, a, b, env, paired)
    ours, ref = _summary(b, table), _summary(a, table)
    difference = _difference(table, a, b, paired)
    difference_record = None if difference is None else asdict(difference)
    mark = {"equivalent": "✓", "differs": "✗", "undecided": "?"}.get(verdict, "·")
    tost = {"margin": same.margin if same else None, "tost_p_value": same.p_value if same else None,
            "detectable_difference": same.detectable if same else None}
    p_text = "–" if p_value is None else f"{p_value:.3f}"
    row = {"cell": cell.label, "metric": table, reference_name: _cell_text(ref, table),
           tested_name: _cell_text(ours, table),
           f"{tested_name} − {reference_name} (95 % CI)": _difference_text(difference, table),
           "p-value": p_text, "": mark}
    csv_row = {"cell": cell.label, "metric": table, **{f"{reference_name}_{k}": v for k, v in ref.items()},
               **{f"{tested_name}_{k}": v for k, v in ours.items()},
               **{f"difference_{k}": (difference_record or {}).get(k) for k in DIFFERENCE_FIELDS},
               "statistic": statistic, "p_value": p_value, "verdict": verdict, **tost}
    record = {"table": f"{comparison.table}:{table}", "env": env, "method": cell.method, "std": cell.std,
              "nsr": cell.nsr, "ours": ours, "reference": {comparison.field: reference_name, **ref},
              "thesis": None, "difference": difference_record, "statistic": statistic,
              "p_value": p_value, "verdict": verdict, "paired": paired, **tost}
    return row, csv_row, record


def _verdict_summary(comparison: Comparison, records: list[dict], paired: bool = False) -> str:
    reference_name, tested_name = comparison.names
    judged = [r for r in records if r["verdict"] != "not judged"]
    equivalent = sum(r["verdict"] == "equivalent" for r in judged)
    differ = sum(r["verdict"] == "differs" for r in judged)
    runs = "seeds both have" if paired else "runs"
    tests = ("the paired t-test of the per-seed differences for means, McNemar's exact test for success rates"
             if paired else "Welch's t-test for means, Boschloo's exact test for success rates")
    intervals = ("paired t; Tango's score interval for success, in percentage points" if paired
                 else "Welch; Newcombe's hybrid score interval for success, in percentage points")
    return (f"{equivalent} of {len(judged)} comparisons show the {comparison.nouns} equivalent within the margin "
            f"(TOST at α = {ALPHA:g}), {differ} differ, {len(judged) - equivalent - differ} undecided "
            f"({len(records) - len(judged)} not judged: fewer than {MIN_SEEDS} {runs} of {comparison.a_noun}); "
            "✓ equivalent (TOST; margins: success ± 10 pp, performance ± 10 % of the task's best thesis "
            f"performance, action norm ± 10 % of {reference_name}'s mean), ✗ differs (difference test p-value < "
            f"0.05: {tests}), ? undecided; differences {tested_name} − {reference_name} with 95 % intervals "
            f"({intervals})")


def _seed_aligned(pairing: Pairing, cells: tuple[Cell, Cell], column: str) -> tuple[np.ndarray, np.ndarray]:
    """The metric ``column`` of the seeds both cells have, in seed order (reference, tested)."""
    reference, tested = cells
    seeds = pairing.reference.values(reference, "seed"), pairing.tested.values(tested, "seed")
    _, first, second = np.intersect1d(*seeds, return_indices=True)  # the common seeds, sorted, and where they are
    return pairing.reference.values(reference, column)[first], pairing.tested.values(tested, column)[second]


def comparison_report(comparison: Comparison, databases: list[Database], env: str, mode: str = "stochastic",
                      steps: int | None = None, paired: bool = False, **filters) -> Report:
    """One row per (cell, metric) that both sides have runs of: each side's mean (95 % t-interval)
    [runs], the difference with its 95 % interval, the test's p-value and the verdict (module docstring).

    :param paired: compare only the seeds both sides of a cell ran, seed by seed (module docstring).
    """
    pairing = comparison_selections(comparison, databases, env, mode, steps, **filters)
    rows, csv_rows, records = [], [], []
    for reference_cell, tested_cell in pairing.pairs:
        for table, column in METRICS.items():
            if paired:
                a, b = _seed_aligned(pairing, (reference_cell, tested_cell), column)
            else:
                a, b = pairing.reference.values(reference_cell, column), pairing.tested.values(tested_cell, column)
            row, csv_row, record = _rows(comparison, comparison.pair_key(reference_cell), table, a, b, env, paired)
            rows.append(row)
            csv_rows.append(csv_row)
            records.append(record)
    reference_name, tested_name = comparison.names
    runs = "seeds both ran, paired by seed" if paired else "runs"
    title = (f"{env}: {tested_name} {comparison.noun} against the {reference_name} reference ({mode} evaluation; "
             f"mean (± 95 % t-interval) [{runs}])")
    return Report(pd.DataFrame(rows), records, title, [_verdict_summary(comparison, records, paired), *pairing.notes],
                  csv_frame=pd.DataFrame(csv_rows))


def plot_comparison_curves(comparison: Comparison, databases: list[Database], env: str, out: str | Path,
                           metric: str = "performance", kind: str = "train_curve", steps: int | None = None,
                           **filters) -> None:
    """Learning curves of both sides overlaid, one panel per cell both have runs of
    (mean and 95 % Student-t band over seeds)."""
    from taskexp.reporting.plots import CURVE_METRICS, CURVE_SOURCES, mean_curves, pyplot, save_figure

    pairing = comparison_selections(comparison, databases, env, steps=steps, **filters)
    plt = pyplot()
    count = len(pairing.pairs)
    fig, axes = plt.subplots(1, count, figsize=(4.6 * count, 3.6), squeeze=False, sharey=True)
    for ax, cells in zip(axes[0], pairing.pairs, strict=True):
        sides = zip(comparison.names, (pairing.reference, pairing.tested), cells, ("tab:blue", "tab:red"),
                    strict=True)
        for name, selection, cell, color in sides:
            one = Selection(selection.runs[selection.runs["cell"] == cell].reset_index(drop=True))
            points = pd.concat([selection_curves(db, one, kind) for db in databases], ignore_index=True)
            for curve in mean_curves(points, metric):
                ax.plot(curve.steps, curve.mean, color=color, label=f"{name} [{curve.seeds}]")
                ax.fill_between(curve.steps, curve.mean - curve.band, curve.mean + curve.band, color=color, alpha=0.2)
        ax.set_title(comparison.pair_key(cells[0]).label, fontsize=9)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, f"no {kind} points stored", transform=ax.transAxes, ha="center")
    axes[0][0].set_ylabel(f"{CURVE_METRICS.get(metric, metric)} ({CURVE_SOURCES.get(kind, kind)})")
    fig.suptitle(f"{env}: {comparison.names[1]} vs. {comparison.names[0]} {comparison.noun}, mean and 95 % CI over "
                 "seeds", fontsize=10)
    save_figure(fig, out)
