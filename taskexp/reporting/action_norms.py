"""``taskexp report --table action-norms``: how many of the thesis' action-norm cells each candidate definition
matches (docs/action_norm.md).

For every candidate (:data:`~taskexp.agents.action_norms.CANDIDATES`, measured by ``taskexp evaluate
--action-norms``, and the two curve candidates :data:`CURVE_CANDIDATES`, read from the runs' ``curve`` rows)
each thesis cell (the thesis' method at one Std and NSR) is judged as the action-norm learning table judges it
(:func:`~taskexp.reporting.verdicts.judge_mean` within :func:`~taskexp.reporting.verdicts.margin`), on the
selected runs of that cell (:func:`~taskexp.reporting.runs.load_selection`: one run group per cell) that have a
measurement. One row per candidate: agree, differ, undecided and not-judged cells, the cells judged, and the
median of ours / thesis over the cells; the JSON records also hold every cell's verdict.

A note checks that ``stochastic_clipped_rms`` reproduces the stored ``rms_action_norm`` of the runs it was
measured on (the largest difference; zero for runs trained alone, float rounding for runs of a batched group).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from taskexp.agents.action_norms import CANDIDATES, STORED_CANDIDATE
from taskexp.errors import TaskexpError
from taskexp.reporting.methods import THESIS_METHOD
from taskexp.reporting.render import Report
from taskexp.reporting.runs import Selection, load_selection, selection_curves
from taskexp.reporting.thesis import thesis_cells, thesis_value
from taskexp.reporting.verdicts import AGREE, DIFFER, LEGEND, NOT_JUDGED_VERDICT, UNDECIDED, counts, judge_mean, \
    margin
from taskexp.storage import Database

CURVE_CANDIDATES = ("curve_last_rms", "curve_mean_rms")
"""The last periodic (stochastic) evaluation's RMS norm of a run, and the mean over all of them."""
ALL_CANDIDATES = (*CANDIDATES, *CURVE_CANDIDATES)
METRIC = "action_norm"


def stored_action_norms(db: Database) -> dict[int, dict]:
    """The newest ``action_norms`` row per training job id of ``db`` (the id its ``summary`` names)."""
    rows: dict[int, dict] = {}
    by_job: dict[int, dict] = {}
    for job, result in db.latest_results("action_norms"):
        by_job.setdefault(job.id, {})[result.kind] = result.data
    for job_id in sorted(by_job):
        found = by_job[job_id]
        if "action_norms" in found and "summary" in found:
            rows[int(found["summary"]["job"])] = found["action_norms"]
    return rows


def candidate_values(db: Database, selection: Selection) -> pd.DataFrame:
    """One row per selected run: ``job_id``, ``cell``, ``seed``, the stored ``rms_action_norm`` and every candidate
    (NaN where the run has no measurement)."""
    measured = stored_action_norms(db)
    runs = selection.runs[selection.runs["database"] == db.url]
    frame = runs[["job_id", "cell", "seed", "rms_action_norm"]].copy().reset_index(drop=True)
    for name in CANDIDATES:
        frame[name] = [np.nan if (row := measured.get(int(job_id))) is None or row.get(name) is None
                       else float(row[name]) for job_id in frame["job_id"]]
    curves = selection_curves(db, selection, "curve")
    last, mean = {}, {}
    if "rms_action_norm" in curves.columns and not curves.empty:
        for job_id, points in curves.sort_values("step").groupby("job_id"):
            norms = points["rms_action_norm"].to_numpy(dtype=float)
            last[int(job_id)], mean[int(job_id)] = float(norms[-1]), float(norms.mean())
    frame["curve_last_rms"] = [last.get(int(job_id), np.nan) for job_id in frame["job_id"]]
    frame["curve_mean_rms"] = [mean.get(int(job_id), np.nan) for job_id in frame["job_id"]]
    return frame


def action_norms_report(db: Database, env: str, steps: int | None = None, power: float | None = None,
                        trainer: str | None = None) -> Report:
    """Per candidate definition, the thesis' action-norm cells that agree, differ or are undecided.

    :param db: the database with the training runs and their ``action_norms`` jobs.
    :param env: the environment (one the thesis tabulates: planar or TIAGo reaching).
    :param steps: :param power: :param trainer: the run filters of the learning tables.
    """
    tabulated = thesis_cells(env, METRIC)
    if not tabulated:
        raise TaskexpError(f"the thesis reports no action-norm table for {env}: nothing to compare")
    selection = load_selection(db, env, "stochastic", steps, power, trainer)
    values = candidate_values(db, selection)
    if values[list(ALL_CANDIDATES)].isna().all().all():
        raise TaskexpError(f"no action_norms measurements or learning curves of the selected {env} runs in {db.url}; "
                           f"run `taskexp evaluate --action-norms --env {env}` first")
    cells = [cell for cell in selection.cells if cell.method == THESIS_METHOD and (cell.std, cell.nsr) in tabulated]
    rows, records = [], []
    for name in ALL_CANDIDATES:
        verdicts, ratios, cell_records = [], [], []
        for cell in cells:
            found = thesis_value(env, METRIC, cell.std, cell.nsr)
            assert found is not None  # cells are tabulated
            thesis, ci = found
            ours = values.loc[values["cell"] == cell, name].to_numpy(dtype=float)
            ours = ours[np.isfinite(ours)]
            verdict = judge_mean(ours, thesis, ci, margin(METRIC, env, thesis))
            verdicts.append(verdict)
            if ours.size:
                ratios.append(float(ours.mean()) / thesis)
            cell_records.append({"std": cell.std, "nsr": cell.nsr, "n": int(ours.size),
                                 "mean": float(ours.mean()) if ours.size else None, "thesis": thesis,
                                 "thesis_ci95": ci, **verdict.fields()})
        count = counts(verdicts)
        judged = len(verdicts) - count[NOT_JUDGED_VERDICT]
        median = float(np.median(ratios)) if ratios else float("nan")
        rows.append({"candidate": name, "agree": count[AGREE], "differ": count[DIFFER], "undecided": count[UNDECIDED],
                     "not judged": count[NOT_JUDGED_VERDICT], "cells": f"{judged} of {len(tabulated)}",
                     "ours / thesis (median)": "–" if not ratios else f"{median:.2f}"})
        records.append({"table": "action-norms", "env": env, "candidate": name, **count, "judged": judged,
                        "thesis_cells": len(tabulated), "median_ratio": median if ratios else None,
                        "cells": cell_records})
    measured = values[np.isfinite(values[STORED_CANDIDATE])]
    difference = float((measured[STORED_CANDIDATE] - measured["rms_action_norm"]).abs().max()) if len(measured) \
        else float("nan")
    notes = [f"{len(measured)} of {len(values)} selected runs have an action_norms measurement; the largest "
             f"|{STORED_CANDIDATE} − stored rms_action_norm| over them is {difference:.3g} (0 for runs trained "
             "alone; float rounding for runs trained in a batched group)",
             f"{len(cells)} of the thesis' {len(tabulated)} cells have runs; candidates and predictions: "
             "docs/action_norm.md",
             LEGEND, *selection.notes]
    title = (f"{env}: thesis action-norm cells (Tables 4.3/A.3, 4.6/A.6) that agree with each candidate "
             "definition of the action norm")
    return Report(pd.DataFrame(rows), records, title, notes, pd.DataFrame([{k: v for k, v in r.items() if k != "cells"}
                                                                           for r in records]))
