"""The shelf ablations of issue 16, side by side: one row per configuration (all seeds of it).

Not a timing: a summary of the runs stored in an ablation database (``--controller-gain``,
``--bias-sigma``, ``--advantage-normalisation``; docs/tsb.md § "Ablations"). Reports pick one
configuration per table cell and name the others in a note, so variants that differ only in an
ablation option are read here instead. Columns per configuration (its label from the method's
``describe`` plus the run options): seeds; the mean undiscounted training return of the first and
of the last 10 updates' training episodes (of 500) and the share of rewarded updates in those
windows; the final stochastic evaluation's performance and success (means over seeds).

Run: ``PYTHONPATH=$PWD .venv/bin/python benchmarks/shelf_ablations.py --db ABLATIONS.sqlite`` (this session:
``results/reproduction/tiago_shelf_v1_ablations.sqlite``).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from taskexp.agents.config import RunConfig
from taskexp.methods import get_method
from taskexp.storage import Database

#: Updates at the start and the end of a run whose training episodes are averaged.
WINDOW = 10


def label(config: RunConfig) -> str:
    """The method's label with the run options that are not its defaults."""
    extra = "" if config.advantage_normalisation is None else f", adv. norm. {config.advantage_normalisation}"
    return get_method(config.method).describe(config.options) + extra


def summarise(db: Database, env: str) -> list[dict]:
    """One dict per configuration (seed aside) of ``env``'s training runs in ``db``."""
    runs: dict[str, dict] = defaultdict(lambda: {"curves": [], "eval": []})
    for job, result in db.latest_results("train", env=env):
        config = RunConfig.from_config(job.config)
        group = json.dumps({k: v for k, v in job.config.items() if k != "seed"}, sort_keys=True, default=str)
        entry = runs[group]
        entry["label"], entry["steps"] = label(config), config.steps
        entry.setdefault("seeds", set()).add(config.seed)
        if result.kind == "train_curve":
            entry["curves"].append(np.asarray(result.data["mean_return"], dtype=float))
        elif result.kind == "eval" and result.data.get("mode") == "stochastic":
            entry["eval"].append((result.data["performance"], result.data["success"]))
    rows = []
    for entry in runs.values():
        curves = entry["curves"]
        first = np.concatenate([c[:WINDOW] for c in curves]) if curves else np.array([np.nan])
        last = np.concatenate([c[-WINDOW:] for c in curves]) if curves else np.array([np.nan])
        evals = np.array(entry["eval"], dtype=float).reshape(-1, 2)
        rows.append({"label": entry["label"], "steps": entry["steps"], "seeds": len(entry["seeds"]),
                     "first": first.mean(), "last": last.mean(), "rewarded_first": (first > 0).mean(),
                     "rewarded_last": (last > 0).mean(), "performance": evals[:, 0].mean() if evals.size else np.nan,
                     "success": evals[:, 1].mean() if evals.size else np.nan})
    return sorted(rows, key=lambda row: row["label"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--db", required=True, help="the ablation database")
    parser.add_argument("--env", default="tiago-shelf-v1")
    args = parser.parse_args()
    rows = summarise(Database(args.db, create=False), args.env)
    print(f"| configuration | steps | seeds | training return, first {WINDOW} updates | last {WINDOW} | "
          f"rewarded updates, first | last | final performance | final success |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['label']} | {r['steps']:,} | {r['seeds']} | {r['first']:.1f} | {r['last']:.1f} | "
              f"{r['rewarded_first']:.0%} | {r['rewarded_last']:.0%} | {r['performance']:.1f} | {r['success']:.0%} |")


if __name__ == "__main__":
    main()
