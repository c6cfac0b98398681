"""The entropy table: one row per stored (or just measured) entropy measurement."""

from __future__ import annotations

import math

import pandas as pd

from taskexp.storage import Database


def _num(value, digits=3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def entropy_frame(records: list[dict], fmt: str) -> pd.DataFrame:
    """Table of entropy records (EntropyRow dicts with ``env``, ``configs``, ``samples``, ``seed`` added).

    CSV gets raw numbers; the other formats get ``value (± ci95)`` cells.
    """
    frame = pd.DataFrame(records)
    if frame.empty:
        return pd.DataFrame(columns=["env", "scope", "method", "power", "NSR %", "E‖u‖²", "RMS ‖u‖", "entropy",
                                     "closed form", "C × S", "seed"])
    frame["_order"] = frame["method"].map({"joint": 0, "jacobian": 1, "taas": 2})
    frame = frame.sort_values(["env", "scope", "norm", "_order", "power", "nsr"], na_position="first")
    if fmt == "csv":
        return frame.drop(columns="_order").reset_index(drop=True)
    return pd.DataFrame({
        "env": frame["env"],
        "scope": frame["scope"],
        "method": frame["method"],
        "power": [("–" if p is None or pd.isna(p) else f"{p:g}") for p in frame["power"]],
        "NSR %": [("–" if v is None or pd.isna(v) else f"{v:g}") for v in frame["nsr"]],
        "E‖u‖²": [f"{v:g}" for v in frame["norm"]],
        "RMS ‖u‖": [_num(v) for v in frame["rms_action_norm"]],
        "entropy": [f"{_num(e)} (± {_num(c)})" for e, c in zip(frame["entropy"], frame["ci95"])],
        "closed form": [_num(v) for v in frame["analytic"]],
        "C × S": [f"{c} × {s}" for c, s in zip(frame["configs"], frame["samples"])],
        "seed": frame["seed"],
    }).reset_index(drop=True)


def stored_entropy_records(db: Database, env: str | None = None) -> list[dict]:
    """Newest stored entropy row per configuration, with its configuration merged in."""
    records = []
    for job, result in db.latest_results("entropy", "entropy"):
        if env and job.config.get("env") != env:
            continue
        records.append({**result.data, "env": job.config["env"], "configs": job.config["configs"],
                        "samples": job.config["samples"], "seed": job.config["seed"]})
    return records
