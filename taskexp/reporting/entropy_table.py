"""The entropy table: one row per stored (or just measured) entropy measurement."""

from __future__ import annotations

import json
import math

import pandas as pd

from taskexp.reporting.render import Report
from taskexp.storage import Database

CONFIG_FIELDS = ("env", "configs", "samples", "seed", "norm_scaling", "beta")
"""The configuration fields a record carries beside its :class:`~taskexp.exploration.measure.EntropyRow`
(``beta``: colored noise only, ``None`` elsewhere)."""

#: Row order of the methods within a (scope, scaling, norm) block.
METHOD_ORDER = {"joint": 0, "jacobian": 1, "taas": 2, "colored": 3}


def _num(value, digits=3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def _optional(value) -> str:
    return "–" if value is None or pd.isna(value) else f"{value:g}"


def _sorted(records: list[dict]) -> pd.DataFrame:
    frame = pd.DataFrame(records)
    for name in ("norm_scaling", "beta"):
        if name not in frame:
            frame[name] = None
    frame["_order"] = frame["method"].map(METHOD_ORDER)
    frame["_scaling"] = frame["norm_scaling"].fillna("")
    frame = frame.sort_values(["env", "scope", "_scaling", "norm", "_order", "power", "nsr", "beta"],
                              na_position="first")
    frame = frame.drop(columns=["_order", "_scaling"]).reset_index(drop=True)
    if frame["beta"].isna().all():  # (no colored rows: the table of every report before colored noise)
        frame = frame.drop(columns=["beta"])
    return frame


def entropy_frame(records: list[dict], fmt: str) -> pd.DataFrame:
    """Table of entropy records (EntropyRow dicts with :data:`CONFIG_FIELDS` added).

    CSV gets raw numbers; the other formats get ``value (± ci95)`` cells. ``scaling`` is the
    norm scaling of a Jacobian method (``–`` for joint and TAAS rows, which have none); a ``β`` column
    (after ``NSR %``) appears where colored-noise rows are among the records.
    """
    if not records:
        return pd.DataFrame(columns=["env", "scope", "method", "power", "NSR %", "scaling", "E‖u‖²", "RMS ‖u‖",
                                     "entropy", "closed form", "C × S", "seed"])
    frame = _sorted(records)
    if fmt == "csv":
        return frame
    table = pd.DataFrame({
        "env": frame["env"],
        "scope": frame["scope"],
        "method": frame["method"],
        "power": [_optional(p) for p in frame["power"]],
        "NSR %": [_optional(v) for v in frame["nsr"]],
        "scaling": [v if isinstance(v, str) else "–" for v in frame["norm_scaling"]],
        "E‖u‖²": [f"{v:g}" for v in frame["norm"]],
        "RMS ‖u‖": [_num(v) for v in frame["rms_action_norm"]],
        "entropy": [f"{_num(e)} (± {_num(c)})" for e, c in zip(frame["entropy"], frame["ci95"], strict=True)],
        "closed form": [_num(row["analytic"]) + _closed_form_mark(row) for row in frame.to_dict("records")],
        "C × S": [f"{c} × {s}" for c, s in zip(frame["configs"], frame["samples"], strict=True)],
        "seed": frame["seed"],
    }).reset_index(drop=True)
    if "beta" in frame:
        table.insert(table.columns.get_loc("NSR %") + 1, "β", [_optional(b) for b in frame["beta"]])
    return table


LINEARISED_MARK = " †"
LINEARISED_NOTE = ("† closed form: the entropy of the linearised step, H(N(0, Δt² J Σ_u Jᵀ)), without clipping "
                   "(docs/entropy.md); a linearisation, not the measured entropy. Marked where p ≥ 1 and it lies "
                   "outside the measurement's 95 % interval: there the step is far from linear (large joint steps "
                   "near singular configurations, clipped actions), and the measured column is the one to read.")


DISPLACEMENT_MARK = " ‡"
DISPLACEMENT_NOTE = ("‡ closed form of a global colored-noise row: the differential entropy of the linearised "
                     "end-effector displacement over one episode, H(N(0, Δt² σ² V_β(T) J Jᵀ)) with V_β(T) the variance "
                     "of an episode's summed noise (T for white noise, growing with β), mean over the starts "
                     "(docs/entropy.md § \"Colored noise\"). Another quantity than the measured column, the "
                     "discrete entropy of the histogram (at most log of the cells): compare it across β, not with "
                     "the measurement.")


def _closed_form_mark(row: dict) -> str:
    if row.get("method") == "colored" and row.get("scope") == "global":
        return DISPLACEMENT_MARK
    return LINEARISED_MARK if _linearisation_differs(row) else ""


def _linearisation_differs(row: dict) -> bool:
    """A Jacobian-method row with p ≥ 1 whose closed form lies outside the measurement's 95 % interval."""
    power, analytic, entropy, ci95 = (row.get(k) for k in ("power", "analytic", "entropy", "ci95"))
    if power is None or analytic is None or pd.isna(power) or pd.isna(analytic) or power < 1:
        return False
    width = 0.0 if ci95 is None or pd.isna(ci95) else float(ci95)
    return entropy is not None and abs(float(analytic) - float(entropy)) > width


def entropy_records(records: list[dict]) -> list[dict]:
    """JSON records of entropy rows: the common report fields (``std`` is null: entropy rows have
    no initial Std; ``ours.n`` is the number of configurations the mean is over) and the
    measurement's own fields (``power``, ``scope``, ``norm``, ``norm_scaling``, ``rms_action_norm``,
    ``analytic``, ``samples``, ``seed``)."""
    out = []
    for r in _sorted(records).to_dict("records"):
        beta = r.get("beta")
        clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        out.append({"table": "entropy", "env": clean["env"], "method": clean["method"], "std": None,
                    "nsr": clean["nsr"], "ours": {"mean": clean["entropy"], "ci95": clean["ci95"],
                                                  "n": clean["configs"]},
                    "thesis": None, "statistic": None, "p_value": None, "verdict": "not judged",
                    **{k: clean[k] for k in ("power", "scope", "norm", "norm_scaling", "rms_action_norm",
                                             "analytic", "samples", "seed")},
                    **({} if beta is None or pd.isna(beta) else {"beta": float(beta)})})
    return out


def entropy_report(records: list[dict]) -> Report:
    frame = entropy_frame(records, "terminal")
    notes = [note for mark, note in ((LINEARISED_MARK, LINEARISED_NOTE), (DISPLACEMENT_MARK, DISPLACEMENT_NOTE))
             if len(frame) and frame["closed form"].str.endswith(mark).any()]
    return Report(frame, entropy_records(records), "Task-space entropy (nats)", notes=notes,
                  csv_frame=entropy_frame(records, "csv"))


def one_series(records: list[dict]) -> list[dict]:
    """Per scope, the records of one measurement series: the (C, S, seed) with the most records (then
    the most configurations). Figures and claims compare methods at the same configurations."""
    from collections import Counter

    chosen = []
    for scope in ("local", "global"):
        series = Counter((r["configs"], r["samples"], r["seed"]) for r in records if r["scope"] == scope)
        if series:
            best = max(series, key=lambda key: (series[key], key[0]))
            chosen += [r for r in records if r["scope"] == scope and (r["configs"], r["samples"], r["seed"]) == best]
    return chosen


def stored_entropy_records(db: Database, env: str | None = None) -> list[dict]:
    """Newest stored entropy row per measurement, with its configuration merged in.

    Jacobian-method rows stored before the norm-scaling option existed are per-configuration
    scaled; they are read as such (:func:`~taskexp.exploration.measure.stored_norm_scaling`) and
    count as the same measurement as a newer row stored with ``norm_scaling = "per-config"``.
    """
    from taskexp.exploration.measure import stored_norm_scaling

    newest: dict[str, tuple[int, dict]] = {}
    for job, result in db.latest_results("entropy", "entropy"):
        config = job.config
        if env and config.get("env") != env:
            continue
        normalised = {**config, "norm_scaling": stored_norm_scaling(config)}
        key = json.dumps(normalised, sort_keys=True, default=str)
        if key not in newest or newest[key][0] < job.id:
            newest[key] = (job.id, {**result.data, **{k: normalised.get(k) for k in CONFIG_FIELDS}})
    return [record for _, record in sorted(newest.values(), key=lambda item: item[0])]
