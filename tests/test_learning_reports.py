"""Learning tables, curves and the sweep/jobs commands against a small hand-made database."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy import stats

from taskexp.jobs.grid import expand_grid
from taskexp.jobs.sweep import plan_sweep
from taskexp.storage import Database

# (std, nsr, seed) -> (mean undiscounted return, discounted return, rms action norm)
RUNS = {
    (1.0, 0.0, 0): (150.0, 80.0, 1.00),
    (1.0, 0.0, 1): (50.0, 20.0, 1.10),
    (1.0, 0.0, 2): (250.0, 90.0, 1.20),
    (1.0, 50.0, 0): (120.0, 70.0, 0.90),
    (1.0, 50.0, 1): (130.0, 75.0, 0.95),
    (1.0, 50.0, 2): (140.0, 72.0, 0.85),
    (0.3, 0.0, 0): (10.0, 3.0, 0.40),
    (0.3, 0.0, 1): (5.0, 1.0, 0.45),
    # (0.3, 50) has no runs: a missing cell
}


def eval_row(mode: str, mean_return: float, performance: float, norm: float) -> tuple[str, dict]:
    return ("eval", {"mode": mode, "episodes": 10, "mean_return": mean_return, "performance": performance,
                     "success": mean_return >= 100, "rms_action_norm": norm})


@pytest.fixture
def learning_db(tmp_db):
    db = Database(tmp_db)
    configs = [c for c in expand_grid("planar-reach", "taas", [1.0, 0.3], range(3), 1000, {"nsr": [0, 50]})
               if (c.std, c.nsr, c.seed) in RUNS]
    plan = plan_sweep(db, [c.to_config() for c in configs])
    for job_id, config in plan.todo:
        ret, perf, norm = RUNS[(config["std"], config["nsr"], config["seed"])]
        curve = [("curve", {"step": step, "mode": "stochastic", "mean_return": ret * step / 1000,
                            "performance": perf * step / 1000}) for step in (0, 500, 1000)]
        db.mark_running(job_id)
        db.finish_job(job_id, [eval_row("stochastic", ret, perf, norm),
                               eval_row("deterministic", ret + 1, perf + 1, norm / 2),
                               *curve])
    return tmp_db


def t_interval(values):
    values = np.asarray(values)
    return stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))


def cells(text: str) -> list[list[str]]:
    """Markdown table cells, without the hover titles (``<span title="...">...</span>``) of verdict cells."""
    text = re.sub(r'<span title="[^"]*">(.*?)</span>', r"\1", text)
    return [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines() if line.startswith("|")]


def test_success_table_in_thesis_format(cli, learning_db):
    code, out, err = cli("report", "--table", "success", "--env", "planar-reach", "--format", "markdown",
                    "--db", learning_db)
    assert code == 0, err
    header, _, std1, std03 = cells(out)
    assert header == ["Std / NSR", "0 %", "50 %"]
    assert std1 == ["1", "67 % [3]", "100 % [3]"]  # rows: Std descending
    assert std03 == ["0.3", "0 % [2]", "–"]  # a missing cell is marked


def test_performance_and_action_norm_cells_are_mean_and_t_interval(cli, learning_db):
    _, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "markdown",
                    "--db", learning_db)
    values = [80.0, 20.0, 90.0]
    assert cells(out)[2][1] == f"{np.mean(values):.1f} (± {t_interval(values):.1f}) [3]"
    _, out, _ = cli("report", "--table", "action-norm", "--env", "planar-reach", "--format", "markdown",
                    "--db", learning_db)
    norms = [0.90, 0.95, 0.85]
    assert cells(out)[2][2] == f"{np.mean(norms):.2f} (± {t_interval(norms):.2f}) [3]"


def test_deterministic_evaluation_is_selectable(cli, learning_db):
    _, out, _ = cli("report", "--table", "action-norm", "--env", "planar-reach", "--format", "csv", "--eval",
                    "deterministic", "--db", learning_db)
    header, *rows = out.splitlines()  # CSV: one row per cell, the mean in its own column
    values = [float(dict(zip(header.split(","), row.split(","), strict=True))["value"]) for row in rows]
    assert any(value == pytest.approx(np.mean([0.45, 0.475, 0.425])) for value in values)


def test_compare_thesis_puts_the_thesis_value_beside_ours(cli, learning_db):
    _code, out, _ = cli("report", "--table", "success", "--env", "planar-reach", "--format", "markdown",
                       "--compare", "thesis", "--db", learning_db)
    header, _, std1, std03 = cells(out)
    assert header == ["Std / NSR", "0 %", "0 % thesis", "50 %", "50 % thesis"]
    assert std1 == ["1", "67 % [3]", "92 % ·", "100 % [3]", "100 % ·"]  # Table A.2; 3 seeds: not judged
    assert std03 == ["0.3", "0 % [2]", "64 % ·", "–", "80 % ·"]
    assert ("0 of 0 cells agree (equivalent within the margin, TOST at α = 0.05), 0 differ, 0 undecided (4 cells "
            "with fewer than 5 seeds of ours not judged)") in out
    _, out, _ = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "markdown",
                    "--compare", "thesis", "--db", learning_db)
    assert cells(out)[2][2] == "82.8 (± 10.4) ·"  # Table A.1


@pytest.mark.parametrize("fmt", ["terminal", "latex", "csv"])
def test_learning_tables_render_in_every_format(cli, learning_db, fmt):
    code, out, err = cli("report", "--table", "success", "--env", "planar-reach", "--format", fmt, "--db", learning_db)
    assert code == 0, err
    assert ("0.666" if fmt == "csv" else "67") in out  # CSV: the rate as a number, not "67 % [3]"


def test_report_errors_are_one_line(cli, learning_db, tmp_path):
    for argv in (["--table", "success"],  # no --env
                 ["--table", "success", "--env", "tiago-reach"],  # no runs of that env
                 ["--table", "speed", "--env", "planar-reach"],
                 ["--table", "success", "--env", "planar-reach", "--compare", "paper"],
                 ["--table", "success", "--env", "planar-reach", "--eval", "greedy"]):
        code, _out, err = cli("report", *argv, "--db", learning_db)
        assert code == 2 and err.startswith("error:") and len(err.strip().splitlines()) == 1, (argv, err)
    code, _, err = cli("report", "--table", "success", "--env", "planar-reach",
                       "--db", str(tmp_path / "missing.sqlite"))
    assert code == 2 and "no database" in err


def test_sweep_dry_run_counts_what_is_missing(cli, tmp_db):
    grid = ["--env", "planar-reach", "--nsr", "0,50", "--std", "1.0", "--seeds", "2", "--steps", "1000", "--db", tmp_db]
    code, out, _ = cli("sweep", *grid, "--dry-run")
    assert code == 0 and out.startswith("4 jobs to run")
    db = Database(tmp_db)
    configs = expand_grid("planar-reach", "taas", [1.0], range(2), 1000, {"nsr": [0, 50]})
    plan = plan_sweep(db, [c.to_config() for c in configs])
    for job_id, _ in plan.todo[:3]:
        db.finish_job(job_id, [eval_row("stochastic", 1.0, 1.0, 1.0)])
    assert cli("sweep", *grid, "--dry-run")[1].startswith("1 jobs to run")
    db.finish_job(plan.todo[3][0], [eval_row("stochastic", 1.0, 1.0, 1.0)])
    assert cli("sweep", *grid, "--dry-run")[1].startswith("0 jobs to run")
    code, out, _ = cli("sweep", *grid)
    assert code == 0 and out.startswith("0 jobs to run")


def test_sweep_rejects_bad_grids(cli, tmp_db):
    for argv in (["--nsr", "0,150"], ["--std", "0,1"], ["--std", "1..0"], ["--seeds", "0"], ["--env", "moon"],
                 ["--method", "sac"], ["--steps", "-5"]):
        code, _, err = cli("sweep", *argv, "--db", tmp_db, "--dry-run")
        assert code == 2 and err.startswith("error:") and "Traceback" not in err, (argv, err)


def test_jobs_lists_statuses_and_failures(cli, learning_db):
    db = Database(learning_db)
    job_id = db.add_job({"kind": "train", "env": "planar-reach", "std": 0.7, "seed": 9}, seed=9)
    db.fail_job(job_id, "ValueError: exploded")
    code, out, _ = cli("jobs", "--db", learning_db)
    assert code == 0 and "train" in out and "8" in out and "1" in out
    code, out, _ = cli("jobs", "--failed", "--db", learning_db)
    assert "ValueError: exploded" in out and out.strip().endswith("1 failed jobs")


def test_plot_curves_writes_a_png(cli, learning_db):
    code, _out, err = cli("plot", "curves", "--env", "planar-reach", "--curve", "curve", "--out", "curves.png",
                          "--db", learning_db)  # schema-1 rows: the periodic evaluation only
    assert code == 0, err
    with open("curves.png", "rb") as handle:
        assert handle.read(8) == b"\x89PNG\r\n\x1a\n"
    code, _, err = cli("plot", "curves", "--env", "planar-reach", "--curve", "curve", "--nsr", "90",
                       "--out", "none.png", "--db", learning_db)
    assert code == 2 and "no learning curves" in err


def test_markdown_cells_escape_the_column_separator():
    import pandas as pd

    from taskexp.reporting.render import render

    frame = pd.DataFrame({"claim": ["|H(90%)−H(0%)| small"], "verdict": ["two\nlines"]})
    lines = render(frame, "markdown").splitlines()
    assert lines[2] == "| \\|H(90%)−H(0%)\\| small | two lines |"
    assert all(line.replace("\\|", "").count("|") == 3 for line in lines)  # two columns: three separators each


def test_bias_initialisations_sort_in_the_thesis_order():
    from taskexp.reporting.methods import Cell
    from taskexp.reporting.runs import cell_order

    cells = [Cell.of("tsb", 1.0, bias_init=name) for name in ("wide", "shifted", "well-informed")] + [Cell("ppo", 1.0)]
    assert [c.bias_init for c in sorted(cells, key=cell_order)] == [None, "well-informed", "shifted", "wide"]
