"""Issue 19: verdicts that mean what they say (TOST equivalence), readable outputs (CSV numbers, LaTeX,
80-column claims, faceted learning curves, a loud regenerate.sh) and the pictures' legends."""

from __future__ import annotations

import io
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from claims_helpers import add_runs, spread, successes
from taskexp import stats
from taskexp.reporting import claims
from taskexp.reporting.verdicts import judge_mean, judge_success, margin
from taskexp.storage import Database

ROOT = Path(__file__).resolve().parents[1]
T24 = scipy.stats.t.ppf(0.975, 24)


# --- 1. verdicts ------------------------------------------------------------------------------------


def test_welch_tost_is_two_one_sided_welch_tests():
    a, b = spread(10.0, 25, 2.0), spread(10.4, 12, 1.5)
    result = stats.welch_equivalence(a.mean(), a.std(ddof=1), a.size, b.mean(), b.std(ddof=1), b.size, 1.0)
    lower = scipy.stats.ttest_ind(b + 1.0, a, equal_var=False, alternative="greater").pvalue
    upper = scipy.stats.ttest_ind(b - 1.0, a, equal_var=False, alternative="less").pvalue
    assert result.p_value == pytest.approx(max(lower, upper), rel=1e-9)
    interval = scipy.stats.ttest_ind(b, a, equal_var=False).confidence_interval(0.90)
    assert (result.difference.low, result.difference.high) == pytest.approx((interval.low, interval.high), rel=1e-9)
    assert result.holds == (result.p_value < 0.05) and result.detectable > 0


@pytest.mark.parametrize("counts", [(25, 25, 25, 25), (23, 25, 25, 25), (0, 25, 0, 25), (20, 25, 12, 15),
                                    (3, 5, 23, 25), (48, 80, 56, 70)])
def test_newcombe_tost_holds_exactly_where_the_90_percent_interval_is_inside_the_margin(counts):
    result = stats.newcombe_equivalence(*counts, 0.10)
    interval = stats.newcombe_difference_ci(*counts, 0.90)
    assert result.difference == interval
    assert result.holds == (interval.low > -0.10 and interval.high < 0.10)
    assert 0.0 <= result.p_value <= 1.0


def test_no_significant_difference_is_not_agreement():
    # The issue's example: 60 % of 5 seeds against the thesis' 92 % of 25 trials is no detectable
    # difference, but nothing like equivalence: undecided, never "agrees".
    few = judge_success(successes(3, 5), 0.92)
    assert few.verdict in ("undecided", "differ") and few.verdict != "agree"
    assert few.equivalence is not None and few.equivalence.detectable > 0.3
    # 0 % of 25 against 0 % of 25: equivalent within ± 10 pp.
    assert judge_success(successes(0, 25), 0.0).verdict == "agree"
    # a wide performance cell with 25 seeds each: undecided; a tight one: agrees; far off: differs.
    scale = margin("performance", "planar-reach", 82.8)
    assert scale == pytest.approx(9.03)
    wide = spread(82.8, 25, 10.4 * 5 / T24)
    assert judge_mean(wide, 82.8, 10.4, scale).verdict == "undecided"
    assert judge_mean(spread(90.0, 25, 2.0), 90.3, 1.5, scale).verdict == "agree"
    assert judge_mean(spread(60.0, 25, 2.0), 90.3, 1.5, scale).verdict == "differ"
    assert margin("action_norm", "planar-reach", 1.06) == pytest.approx(0.106)
    assert margin("success", "tiago-reach", 0.5) == 0.10


def test_verdict_describes_its_numbers():
    verdict = judge_success(successes(12, 25), 0.48)
    text = verdict.describe(100, " pp")
    assert "p-value" in text and "TOST p-value" in text and "margin ± 10 pp" in text and "80 % power" in text
    fields = verdict.fields()
    assert set(fields) >= {"p_value", "tost_p_value", "margin", "detectable_difference", "difference"}


def test_claims_write_p_values_as_p_value_and_keep_p_for_the_power():
    a = claims.Side("NSR 50 %", 85.0, 5.0, 10)
    b = claims.Side("NSR 90 %", 84.0, 5.0, 10)
    c = claims.Side("NSR 0 %", 60.0, 5.0, 10)
    within = claims.judge_pairs([("Std 1", a, b)])
    assert within.verdict == claims.UNDECIDED and "p-value = " in within.detail
    assert re.search(r"\bp = ", within.detail) is None
    held = claims.judge_pairs([("Std 1", a, c)])
    refuted = claims.judge_pairs([("Std 1", c, a)])
    assert held.verdict == claims.CONFIRMED and "p-value = " in held.detail
    assert refuted.verdict == claims.REFUTED and "reverse p-value = " in refuted.detail
    missing = claims.judge_pairs([("Std 1", a, claims.Side("NSR 90 %", 84.0, 5.0, 3))])
    assert missing.verdict == claims.NOT_ENOUGH  # under the seed rule: not enough data, not undecided
    for item in claims.CLAIMS:  # statistic texts: "p-value" for the test, "p" only for a power
        for match in re.finditer(r"\bp = ([^ ,;)]+)", item.statistic + " " + item.text):
            assert re.fullmatch(r"[−-]?\d+(\.\d+)?", match.group(1)), (item.text, match.group(0))


# --- 2. readable outputs ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_db(tmp_path_factory):
    db = Database(str(tmp_path_factory.mktemp("v2") / "v2.sqlite"))
    add_runs(db, "planar-reach", "taas", 1.0, 0.0, performance=spread(82.8, 6, 10.0), success=successes(6, 6),
             norm=spread(1.06, 6, 0.03))
    add_runs(db, "planar-reach", "taas", 1.0, 50.0, performance=spread(40.0, 6, 3.0), success=successes(2, 6))
    add_runs(db, "planar-reach", "ppo", 1.0, None, performance=spread(80.0, 6, 5.0), success=successes(6, 6))
    return db.url


@pytest.mark.parametrize("table", ["success", "performance", "action-norm", "claims"])
def test_csv_has_no_display_strings(cli, small_db, table):
    code, out, err = cli("report", "--table", table, "--env", "planar-reach", "--format", "csv", "--db", small_db,
                         *(["--compare", "thesis"] if table != "claims" else []))
    assert code == 0, err
    frame = pd.read_csv(io.StringIO(out))
    if table != "claims":
        assert {"value", "ci95", "n", "p_value", "verdict", "tost_p_value"} <= set(frame.columns)
        assert pd.api.types.is_numeric_dtype(frame["value"]) and pd.api.types.is_numeric_dtype(frame["n"])
        assert not re.search(r"\d %|\(± |\[\d+\]|[✓✗?]", out)  # no "92 %", "(± 0.18)", "[5]", marks
    else:  # claims are text: claim, verdict, detail, statistic, source in their own columns
        assert list(frame.columns) == ["claim", "source", "statistic", "verdict", "detail"]


def test_improvement_csv_is_numbers(cli, small_db):
    code, out, err = cli("report", "--table", "improvement", "--env", "planar-reach", "--a", "taas:nsr=0", "--b",
                         "ppo", "--format", "csv", "--db", small_db)
    assert code == 0, err
    frame = pd.read_csv(io.StringIO(out))
    assert pd.api.types.is_numeric_dtype(frame["ours_mean"]) and "ours_low" in frame


def _check_latex(text: str) -> None:
    """A small validity check of generated LaTeX: ASCII only, balanced braces and math shifts, no bare
    special characters, one ``&`` fewer than columns per row."""
    assert text.isascii(), sorted({c for c in text if not c.isascii()})
    body = re.sub(r"\\[\\%&_#${}]", "", text.replace("\\\\", ""))
    assert body.count("{") == body.count("}")
    assert body.count("$") % 2 == 0
    assert not re.search(r"(?<!\\)[%_#]", text.replace(r"\\", ""))
    match = re.search(r"\\begin\{tabular\}\{(l+)\}", text)
    assert match is not None, "no tabular"
    columns = match.group(1)
    rows = [line for line in text.splitlines() if line.endswith(r"\\")]
    assert rows and all(re.sub(r"\\&", "", row).count("&") == len(columns) - 1 for row in rows)


@pytest.mark.parametrize("table", ["success", "performance", "claims"])
def test_latex_output_is_valid(cli, small_db, table, tmp_path):
    code, out, err = cli("report", "--table", table, "--env", "planar-reach", "--format", "latex", "--db", small_db,
                         *(["--compare", "thesis"] if table != "claims" else []))
    assert code == 0, err
    _check_latex(out)
    import shutil

    if shutil.which("pdflatex"):  # compile where a TeX installation exists
        source = tmp_path / "t.tex"
        source.write_text("\\documentclass{article}\\begin{document}\n" + out + "\\end{document}\n")
        done = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", source.name], cwd=tmp_path,
                              capture_output=True, timeout=120)
        assert done.returncode == 0, done.stdout[-2000:]


def test_claims_table_fits_80_columns(cli, small_db, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    code, out, err = cli("report", "--table", "claims", "--env", "planar-reach", "--db", small_db)
    assert code == 0, err
    assert max(map(len, out.splitlines())) <= 80
    assert "[1] statistic:" in out  # the long columns as footnotes


def _curve_db(path: Path, stds: list[float], nsrs: list[float], points: int = 3) -> str:
    db = Database(str(path))
    steps = np.arange(points) * 3000.0
    for std in stds:
        for nsr in nsrs:
            add_runs(db, "planar-reach", "taas", std, nsr, performance=list(spread(50.0, 5, 1.0)),
                     curves=[(steps.tolist(), np.linspace(0, 80, points).tolist())] * 5)
    return db.url


def test_plot_curves_facets_by_std_or_refuses(cli, tmp_path):
    many = _curve_db(tmp_path / "many.sqlite", [1.0, 0.5, 0.3], [0.0, 50.0, 90.0, 100.0])  # 12 cells
    code, _out, err = cli("plot", "curves", "--env", "planar-reach", "--out", str(tmp_path / "f.png"), "--db", many)
    assert code == 0, err
    import matplotlib.image

    height, width = matplotlib.image.imread(tmp_path / "f.png").shape[:2]
    assert height > width  # three panels, one above the other
    too_many = _curve_db(tmp_path / "wide.sqlite", [1.0], [float(n) for n in range(12)])  # 12 cells at one Std
    code, _, err = cli("plot", "curves", "--env", "planar-reach", "--out", str(tmp_path / "g.png"), "--db", too_many)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert all(flag in err for flag in ("--std", "--nsr", "--method"))


def test_plot_curves_warns_of_single_points_and_has_the_options_its_hint_names(cli, tmp_path):
    short = _curve_db(tmp_path / "short.sqlite", [1.0], [0.0], points=1)
    code, _, err = cli("plot", "curves", "--env", "planar-reach", "--out", str(tmp_path / "s.png"), "--db", short)
    assert code == 0 and "warning: 1 of 1 cells have a single curve point (step 0)" in err
    code, help_text, _ = cli("plot", "curves", "--help")
    from taskexp.reporting import runs

    hint = re.findall(r"--[a-z-]+", Path(runs.__file__).read_text().split("choose another")[0].rsplit("\n", 3)[-1])
    assert hint and all(flag in help_text for flag in hint)  # the selection note's flags exist here
    assert "--trainer" in help_text and "--power" in help_text


def test_regenerate_fails_loudly_without_taskexp_and_writes_nothing(tmp_path):
    script = ROOT / "results" / "regenerate.sh"
    text = script.read_text()
    assert "set -Eeuo pipefail" in text
    before = {p: p.stat().st_mtime_ns for p in (ROOT / "results").glob("*.md")}
    folders = set((ROOT / "results").glob(".regenerate.*"))  # (another regenerate.sh may be running)
    done = subprocess.run(["bash", str(script)], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "TASKEXP": str(tmp_path / "no-taskexp")})
    assert done.returncode != 0 and "error:" in done.stderr and "make demo" in done.stderr
    failing = tmp_path / "failing-taskexp"
    failing.write_text("#!/bin/sh\necho partial output\nexit 3\n")
    failing.chmod(0o755)
    done = subprocess.run(["bash", str(script)], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "TASKEXP": str(failing)})
    assert done.returncode != 0 and "failed" in done.stderr
    assert {p: p.stat().st_mtime_ns for p in (ROOT / "results").glob("*.md")} == before  # nothing half-written
    assert set((ROOT / "results").glob(".regenerate.*")) <= folders  # its temporary folder is gone


# --- 3. pictures ------------------------------------------------------------------------------------------


@pytest.fixture
def captured(monkeypatch):
    """The figures that would be saved, instead of saving them."""
    from taskexp.reporting import plots

    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, out: figures.append(fig))
    return figures


def test_scene_trace_has_a_legend_and_a_thick_contrasting_line(captured):
    from taskexp.reporting.ch5_figures import TRACE_COLOR, plot_scene_trace

    image = np.full((120, 160, 3), 200, dtype=np.uint8)
    camera = ((2.0, 0.0, 1.0), (0.0, 0.0, 0.8), 60.0)
    positions = np.array([[0.3, 0.0, 0.8], [0.4, 0.1, 0.9], [0.5, 0.0, 1.0]])
    plot_scene_trace(image, camera, positions, "trace.png")
    (fig,) = captured
    ax = fig.axes[0]
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert labels[0].startswith("end-effector trace (2 steps)") and {"start", "end", "goal"} <= set(labels)
    line = next(line for line in ax.get_lines() if line.get_color() == TRACE_COLOR and line.get_linestyle() == "-")
    assert line.get_linewidth() >= 2.5


def test_sample_patterns_have_axis_labels_and_explain_the_crosses(captured):
    import taskexp.robots
    from taskexp.reporting.plots import plot_sample_patterns

    robot = taskexp.robots.load("planar4")
    plot_sample_patterns(robot, np.zeros(robot.n) + 0.3, "samples.png", powers=(0.0, 1.0), samples=20)
    (fig,) = captured
    legend = " ".join(text.get_text() for text in fig.legends[0].get_texts())
    assert "principal axes of the manipulability ellipse" in legend and "cross" in legend and "sample" in legend
    assert all(ax.get_xlabel() for ax in fig.axes) and fig.axes[1].get_ylabel() == "Δy [m]"


def test_entropy_table_marks_the_closed_form_as_a_linearisation_where_it_differs():
    from taskexp.reporting.entropy_table import LINEARISED_MARK, entropy_report

    base = {"env": "planar-reach", "scope": "local", "method": "jacobian", "nsr": None, "norm": 0.5,
            "rms_action_norm": 0.7, "ci95": 0.05, "configs": 100, "samples": 100, "seed": 0, "norm_scaling": "mean"}
    records = [{**base, "power": 0.0, "entropy": -3.0, "analytic": -2.9},  # p < 1: never marked
               {**base, "power": 1.0, "entropy": -3.2, "analytic": -3.6},  # p ≥ 1, outside the interval: marked
               {**base, "power": 2.0, "entropy": -3.5, "analytic": -3.52}]  # inside the interval: not marked
    report = entropy_report(records)
    marks = [text.endswith(LINEARISED_MARK) for text in report.frame["closed form"]]
    assert marks == [False, True, False]
    assert any("linearis" in note for note in report.notes)
