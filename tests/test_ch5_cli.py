"""The chapter-5 commands a user runs after a shelf sweep: `plot curves` (Figs. 5.4, 5.8), `plot bias`
(Figs. 5.5, 5.6), `show --bias-init` (Fig. 5.7), the shelf tables and claims, on databases holding the
trainer's real row formats (RunConfig configurations, arrays of ``curve`` / ``train_curve``, the ``bias`` row)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.path import Path
from scipy import stats

from taskexp.agents.config import RunConfig
from taskexp.methods.bias_init import bias_prior, goal_region
from taskexp.reporting.claims import CONFIRMED, NOT_ENOUGH, REFUTED, ClaimData, bias_offset_along_x
from taskexp.storage import Database

SHELF_STEPS = [0, 10_000, 20_000, 30_000]


def t_band(values) -> float:
    values = np.asarray(values, dtype=float)
    return float(stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / np.sqrt(values.size))


def bias_row(goals: np.ndarray, offset, steps=SHELF_STEPS, x_prior=(0.64, -0.25, 0.89)) -> dict:
    """A ``bias`` row as ``TSBPPO.bias_row`` stores it: per update the goals and the bias means ``goal + offset``;
    the final bias policy ``μ(c) = x_prior + W (c − x_prior) + w₀ = c + offset`` (W = I, w₀ = offset)."""
    offset = np.asarray(offset, dtype=float)
    prior = np.asarray(x_prior)
    updates, episodes, dim = goals.shape
    return {"step": list(steps[:updates]), "sigma": np.linspace(0.17, 0.1, updates).tolist(),
            "mean": (goals + offset).round(5).tolist(), "goal": goals.round(5).tolist(),
            "sample": (goals + offset).round(5).tolist(), "episodes": episodes, "x_prior": prior.tolist(),
            "initial_sigma": 0.17, "final_weight": np.eye(dim).tolist(), "final_offset": offset.tolist(),
            "final_sigma": 0.1}


def store_run(db: Database, method: str, seed: int, final: float, train_curve, bias_init: str | None = None,
              env: str = "tiago-shelf", bias: dict | None = None, steps: int = 40_000) -> None:
    """One finished run with the rows the SB3 trainer writes."""
    config = RunConfig(env, method, std=1.0, seed=seed, steps=steps, bias_init=bias_init).to_config()
    evals: list[tuple[str, dict]] = [
        ("eval", {"mode": mode, "episodes": 10, "mean_return": 2 * final, "performance": final,
                  "success": final > 50, "rms_action_norm": 0.5 + seed / 10})
        for mode in ("stochastic", "deterministic")]
    train = {"step": SHELF_STEPS[:len(train_curve)], "mean_return": [2 * v for v in train_curve],
             "performance": list(map(float, train_curve)), "episodes": 20}
    curve = {"step": [0, steps], "mean_return": [0.0, 2 * final], "performance": [0.0, final],
             "success": [0.0, float(final > 50)], "rms_action_norm": [1.0, 0.5], "episodes": 10}
    rows: list[tuple[str, dict]] = [*evals, ("curve", curve), ("train_curve", train)]
    rows += [("bias", bias)] if bias else []
    rows.append(("summary", {"steps": steps, "wall_s": 1.0, "steps_per_s": steps, "trainer": "sb3"}))
    db.finish_job(db.start_job(config, seed=seed), rows)


# seed → training curve per (method, bias_init); TSB red above PPO blue, RRL green in between
CURVES = {("ppo", None): [[0, 10, 20, 30], [2, 12, 26, 31], [1, 14, 22, 35]],
          ("rrl", None): [[50, 55, 60, 62], [52, 53, 64, 60], [49, 58, 61, 66]],
          ("tsb", "well-informed"): [[20, 40, 70, 90], [22, 45, 75, 95], [18, 38, 72, 99]],
          ("tsb", "shifted"): [[5, 30, 65, 88], [7, 31, 60, 90], [6, 28, 70, 92]],
          ("tsb", "wide"): [[10, 35, 66, 91], [12, 30, 68, 89], [9, 33, 64, 93]]}


@pytest.fixture(scope="module")
def shelf_db(tmp_path_factory):
    """Read by every test that uses it (built once: the commands under test only read it)."""
    url = f"sqlite:///{tmp_path_factory.mktemp('shelf') / 'results.sqlite'}"
    db = Database(url)
    rng = np.random.default_rng(0)
    for (method, init), curves in CURVES.items():
        for seed, curve in enumerate(curves):
            goals = rng.uniform([0.55, -0.48, 0.65], [0.73, -0.02, 1.13], (4, 20, 3))
            bias = bias_row(goals, [0.05 + 0.01 * seed, 0.002, -0.001]) if method == "tsb" else None
            store_run(db, method, seed, curve[-1], curve, init, bias=bias)
    return url


@pytest.fixture
def figures(monkeypatch):
    """Capture the figures the plotting functions save (instead of writing them)."""
    import matplotlib.pyplot as plt

    from taskexp.reporting import ch5_figures, plots

    saved: list = []

    def capture(fig, out):
        saved.append(fig)
        with open(out, "wb") as handle:
            handle.write(b"captured")

    monkeypatch.setattr(plots, "save_figure", capture)
    monkeypatch.setattr(ch5_figures, "save_figure", capture)
    yield saved
    for fig in saved:
        plt.close(fig)


def lines_of(ax) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    """Legend label → (x, y, colour) of the curves of an axis."""
    return {line.get_label(): (np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float),
                               to_hex(line.get_color())) for line in ax.get_lines()}


# --- plot curves: Figs. 5.4 and 5.8 ------------------------------------------------------------------


def test_fig_5_4_mean_curves_with_student_t_bands_in_the_thesis_colours(cli, shelf_db, figures):
    code, out, err = cli("plot", "curves", "--env", "tiago-shelf", "--method", "ppo,rrl,tsb", "--out", "fig5_4.png",
                         "--db", shelf_db)
    assert code == 0, err
    assert out.strip() == "wrote fig5_4.png"
    # TSB's default initialisation, as `taskexp sweep --method tsb` runs it; the others are named on stderr
    assert "runs with bias init shifted, wide are stored too" in err
    (fig,) = figures
    (ax,) = fig.axes
    lines = lines_of(ax)
    assert set(lines) == {"PPO [3]", "RRL [3]", "TSB (well-informed) [3]"}
    colours = {label: colour for label, (_, _, colour) in lines.items()}
    assert colours["PPO [3]"] == to_hex("tab:blue") and colours["RRL [3]"] == to_hex("tab:green")
    assert colours["TSB (well-informed) [3]"] == to_hex("tab:red")
    steps, mean, _ = lines["RRL [3]"]
    np.testing.assert_array_equal(steps, SHELF_STEPS)
    np.testing.assert_allclose(mean, np.mean(CURVES[("rrl", None)], axis=0))
    # the band: mean ± t_{0.975, 2} s / √3 at every step, checked by hand at step 10 000
    band = next(p for p in ax.collections if to_hex(p.get_facecolor()[0][:3]) == to_hex("tab:green"))
    vertices = band.get_paths()[0].vertices
    at_10k = vertices[np.isclose(vertices[:, 0], 10_000), 1]
    values = [55, 53, 58]
    np.testing.assert_allclose(sorted(set(np.round(at_10k, 9))),
                               [np.mean(values) - t_band(values), np.mean(values) + t_band(values)])
    assert t_band(values) == pytest.approx(4.303 * np.std(values, ddof=1) / np.sqrt(3), rel=1e-3)
    # which curve and which band, said on the figure
    assert ax.get_ylabel() == "discounted return (training episodes of every update)"
    assert fig._suptitle.get_text() == ("tiago-shelf: mean learning curves, training episodes of every update\n"
                                        "95 % Student-t confidence bands over seeds; [n] = seeds")
    assert ax.get_legend().get_title().get_text() == "Std 1"  # shared by every curve: said once


def test_fig_5_8_bias_initialisations_full_and_zoomed_and_until_cuts(cli, shelf_db, figures):
    code, _, err = cli("plot", "curves", "--env", "tiago-shelf", "--method", "tsb", "--bias-init",
                       "well-informed,shifted,wide", "--zoom", "10000", "--out", "fig5_8.png", "--db", shelf_db)
    assert code == 0, err
    full, zoomed = figures[0].axes
    assert set(lines_of(full)) == set(lines_of(zoomed)) == {"TSB (well-informed) [3]", "TSB (shifted) [3]",
                                                            "TSB (wide) [3]"}
    assert {c for _, _, c in lines_of(full).values()} == {to_hex(c) for c in ("tab:red", "tab:orange", "tab:purple")}
    assert max(x.max() for x, _, _ in lines_of(full).values()) == 30_000
    assert max(x.max() for x, _, _ in lines_of(zoomed).values()) == 10_000
    assert zoomed.get_title() == "first 10,000 steps"
    # --until cuts the data: no point after it, and the means before it unchanged
    code, _, err = cli("plot", "curves", "--env", "tiago-shelf", "--method", "tsb", "--bias-init", "shifted",
                       "--until", "15000", "--out", "cut.png", "--db", shelf_db)
    assert code == 0, err
    ((steps, mean, _),) = lines_of(figures[1].axes[0]).values()
    np.testing.assert_array_equal(steps, [0, 10_000])
    np.testing.assert_allclose(mean, np.mean(CURVES[("tsb", "shifted")], axis=0)[:2])
    # --seeds picks trials (Fig. 5.8 uses 5 per initialisation); one seed: no band
    code, _, err = cli("plot", "curves", "--env", "tiago-shelf", "--method", "rrl", "--seeds", "1", "--out", "one.png",
                       "--db", shelf_db)
    assert code == 0, err
    ((label, (_, mean, _)),) = lines_of(figures[2].axes[0]).items()
    assert label == "RRL [1]" and mean.tolist() == CURVES[("rrl", None)][1]


def test_periodic_evaluation_curves_and_other_metrics(cli, shelf_db, figures):
    code, _, err = cli("plot", "curves", "--env", "tiago-shelf", "--method", "ppo", "--curve", "curve", "--metric",
                       "success", "--out", "eval.png", "--db", shelf_db)
    assert code == 0, err
    ax = figures[0].axes[0]
    assert ax.get_ylabel() == "success rate (periodic evaluation, stochastic policy)"
    ((steps, mean, _),) = lines_of(ax).values()
    np.testing.assert_array_equal(steps, [0, 40_000])
    np.testing.assert_allclose(mean, [0, 0])


def test_planar_curves_keep_working_in_both_layouts(cli, tmp_db, figures):
    """Schema-1 rows (one ``curve`` row per point) and schema-2 arrays; labels leave out the shared Std."""
    db = Database(tmp_db)
    for nsr in (0.0, 50.0):
        for seed in range(2):
            config = RunConfig("planar-reach", "taas", std=1.0, seed=seed, steps=1000, nsr=nsr).to_config()
            rows = [("eval", {"mode": "stochastic", "episodes": 10, "mean_return": 1.0, "performance": 1.0,
                              "success": False, "rms_action_norm": 1.0})]
            rows += [("curve", {"step": step, "mode": "stochastic", "mean_return": step / 100 + seed + nsr,
                                "performance": step / 200 + nsr}) for step in (0, 500, 1000)]
            db.finish_job(db.start_job(config, seed=seed), rows)
    code, _, err = cli("plot", "curves", "--env", "planar-reach", "--out", "x.png", "--db", tmp_db)
    assert code == 2 and "--curve curve" in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("plot", "curves", "--env", "planar-reach", "--curve", "curve", "--metric", "mean_return",
                       "--out", "x.png", "--db", tmp_db)
    assert code == 0, err
    lines = lines_of(figures[0].axes[0])
    assert set(lines) == {"TAAS, NSR 0 % [2]", "TAAS, NSR 50 % [2]"}
    np.testing.assert_allclose(lines["TAAS, NSR 50 % [2]"][1], [50.5, 55.5, 60.5])


@pytest.mark.parametrize("argv, message", [
    (["--until", "0"], "--until must be a positive"),
    (["--zoom", "20000", "--until", "10000"], "--zoom (20,000) must be below --until"),
    (["--metric", "speed"], "--metric must be one of"),
    (["--curve", "eval"], "--curve must be one of"),
    (["--method", "sac"], "unknown method 'sac'"),
    (["--bias-init", "narrow"], "--bias-init must be one of"),
    (["--seeds", "-1"], "--seeds needs whole non-negative numbers"),
    (["--metric", "success"], "success and rms_action_norm come from --curve curve"),
    (["--until", "-5"], "--until must be a positive"),
    (["--seeds", "7"], "no learning curves"),
])
def test_plot_curves_errors_are_one_line(cli, shelf_db, argv, message):
    code, _, err = cli("plot", "curves", "--env", "tiago-shelf", *argv, "--out", "x.png", "--db", shelf_db)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


# --- plot bias: Figs. 5.5 and 5.6 -----------------------------------------------------------------------


def test_fig_5_5_and_5_6_from_the_stored_bias_row(cli, shelf_db, figures):
    code, _, err = cli("plot", "bias", "--env", "tiago-shelf", "--seed", "2", "--updates", "2", "--out", "bias.png",
                       "--db", shelf_db)
    assert code == 0, err
    fig = figures[0]
    positions, tracking = fig.subfigs
    (row,) = [result.data for job, result in Database(shelf_db).latest_results("train", "bias", seed=2)
              if job.config["bias_init"] == "well-informed"]
    goals = np.asarray(row["goal"])
    last = goals[-2:].reshape(-1, 3)
    # Fig. 5.5: 3-D view + x–y, x–z, y–z; red goals of the last 2 updates, blue μ(c) of the final bias policy
    assert len(positions.axes) == 4 and positions.axes[0].name == "3d"
    xz = positions.axes[2]
    red, blue = xz.collections
    np.testing.assert_allclose(red.get_offsets(), last[:, [0, 2]])
    np.testing.assert_allclose(blue.get_offsets(), last[:, [0, 2]] + [0.07, -0.001], atol=1e-9)
    assert (xz.get_xlabel(), xz.get_ylabel()) == ("x [m]", "z [m]")
    # Fig. 5.6: per axis (x, y, z) the goals and means over training, then the offset and its median per update
    assert len(tracking.axes) == 6
    top_x, bottom_x = tracking.axes[0], tracking.axes[3]
    assert top_x.get_title() == "(a) x axis"
    np.testing.assert_allclose(top_x.collections[0].get_offsets(),
                               np.stack([np.repeat(SHELF_STEPS, 20), goals[..., 0].ravel()], axis=1))
    (median,) = [line for line in bottom_x.get_lines() if line.get_label() == "median per update"]
    np.testing.assert_allclose(median.get_ydata(), [0.07] * 4, atol=2e-5)  # stored to 1e-5
    code, _, err = cli("plot", "bias", "--env", "tiago-shelf", "--seed", "0", "--figure", "tracking",
                       "--bias-init", "wide", "--out", "tracking.png", "--db", shelf_db)
    assert code == 0, err
    assert len(figures[1].subfigs) == 1 and len(figures[1].axes) == 6


@pytest.mark.parametrize("argv, message", [
    (["--seed", "7"], "no finished TSB (well-informed) run of tiago-shelf with seed 7; stored seeds: 0, 1, 2"),
    (["--seed", "0", "--steps", "5"], "no finished training runs for tiago-shelf match"),
    (["--seed", "0", "--bias-init", "narrow"], "--bias-init must be one of"),
    (["--seed", "0", "--figure", "map"], "--figure must be one of both, positions, tracking"),
    (["--seed", "0", "--env", "tiago-reach"], "no finished training runs for tiago-reach"),
    (["--seed", "0", "--env", "moon"], "unknown env 'moon'"),
    (["--seed", "0", "--updates", "0"], "--updates must be at least 1"),
])
def test_plot_bias_errors_are_one_line(cli, shelf_db, argv, message):
    code, _, err = cli("plot", "bias", *argv, "--out", "x.png", "--db", shelf_db)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_plot_bias_asks_for_the_std_where_runs_of_several_are_stored(cli, tmp_db, figures):
    db = Database(tmp_db)
    for std in (1.0, 0.5):
        config = RunConfig("planar-reach", "tsb", std=std, seed=0, steps=3000).to_config()
        goals = np.full((1, 10, 2), [2.0, 1.0])
        db.finish_job(db.start_job(config, seed=0), [
            ("eval", {"mode": "stochastic", "episodes": 10, "mean_return": 1.0, "performance": 1.0,
                      "success": False, "rms_action_norm": 1.0}),
            ("bias", bias_row(goals, [std, 0.0], x_prior=(0.0, 0.0)))])
    code, _, err = cli("plot", "bias", "--env", "planar-reach", "--seed", "0", "--out", "x.png", "--db", tmp_db)
    assert code == 2 and "at Stds 0.5, 1; choose one with --std" in err
    code, _, err = cli("plot", "bias", "--env", "planar-reach", "--seed", "0", "--std", "0.5", "--out", "x.png",
                       "--db", tmp_db)
    assert code == 0, err
    np.testing.assert_allclose(figures[0].subfigs[0].axes[0].collections[1].get_offsets(), [[2.5, 1.0]] * 10)
    code, _, err = cli("plot", "bias", "--env", "planar-reach", "--seed", "0", "--std", "0.7", "--out", "x.png",
                       "--db", tmp_db)
    assert code == 2 and "with seed 0 and Std 0.7; stored seeds: none" in err


def test_plot_bias_without_tsb_runs_or_database(cli, tmp_db, tmp_path):
    db = Database(tmp_db)
    store_run(db, "ppo", 0, 10.0, [0, 10])
    code, _, err = cli("plot", "bias", "--env", "tiago-shelf", "--seed", "0", "--out", "x.png", "--db", tmp_db)
    assert code == 2 and "no finished TSB (well-informed) run of tiago-shelf; run `taskexp train" in err
    code, _, err = cli("plot", "bias", "--seed", "0", "--out", "x.png", "--db", tmp_path / "none.sqlite")
    assert code == 2 and "no database" in err and not (tmp_path / "none.sqlite").exists()


# --- show --bias-init: Fig. 5.7 ----------------------------------------------------------------------------


def test_projected_sphere_outline_lands_on_the_rendered_sphere(tmp_path):
    """The 2σ silhouette of Fig. 5.7 (project_points + outline) bounds the pixels the renderer paints for a sphere."""
    from taskexp.envs.tiago import TiagoShelfEnv
    from taskexp.reporting.ch5_figures import _outline, project_points, sphere_points

    env = TiagoShelfEnv()
    try:
        env.reset(seed=0)
        before = env.render_image(320, 240, show_goal=False)
        centre, radius = np.array([0.3, -0.9, 1.4]), 0.12  # in free space, in front of nothing
        env.sim.add_visual_sphere(centre, radius, (0.0, 0.0, 1.0, 1.0))
        after = env.render_image(320, 240, show_goal=False)
    finally:
        env.close()
    rows, columns = np.nonzero(np.abs(after.astype(int) - before.astype(int)).sum(-1) > 60)
    outline = _outline(project_points(sphere_points(centre, radius), env.camera, 320, 240))
    # every painted pixel (its centre at +0.5) lies inside the silhouette; far pixels do not
    assert Path(outline).contains_points(np.stack([columns + 0.5, rows + 0.5], axis=1)).all()
    beside = [[columns.max() + 4.5, rows.mean()], [columns.min() - 3.5, rows.mean()]]
    assert not Path(outline).contains_points(beside).any()
    # and the silhouette touches the painted disc left, right and at the top (TinyRenderer's sphere
    # mesh falls about 2 px short of the true sphere at the bottom)
    np.testing.assert_allclose([columns.min(), columns.max() + 1, rows.min()],
                               [outline[:, 0].min(), outline[:, 0].max(), outline[:, 1].min()], atol=1.0)


def test_show_bias_init_draws_centre_and_2_sigma_sphere_into_the_scene(cli, figures):
    from taskexp.envs.tiago import TiagoShelfEnv
    from taskexp.reporting.ch5_figures import project_points

    code, out, err = cli("show", "--env", "tiago-shelf", "--bias-init", "well-informed,shifted,wide", "--width", "240",
                         "--height", "180", "--out", "fig5_7.png")
    assert code == 0, err
    assert out.strip() == "wrote fig5_7.png"
    axes = figures[0].axes
    assert len(axes) == 3
    for ax, init in zip(axes, ("well-informed", "shifted", "wide"), strict=True):
        prior = bias_prior("tiago-shelf", init)
        assert ax.get_images()[0].get_array().shape == (180, 240, 3)
        centre = [line for line in ax.get_lines() if line.get_marker() == "o"]
        np.testing.assert_allclose(np.concatenate([c.get_xydata()[0] for c in centre]),
                                   project_points(prior.centre[None], TiagoShelfEnv.camera, 240, 180)[0])
        assert init in ax.get_title() and f"2σ = {2 * prior.sigma:.3f} m" in ax.get_title()
        boxes = [line for line in ax.get_lines() if to_hex(line.get_color()) == to_hex("tab:red")]
        assert len(boxes) == 12 * len(goal_region("tiago-shelf").boxes)  # every edge of both compartments
    # the wide sphere's outline is twice as large as the well-informed one's (same centre)
    widths = [np.ptp(max((line.get_xdata() for line in ax.get_lines() if len(line.get_xdata()) > 2), key=len))
              for ax in (axes[0], axes[2])]
    assert widths[1] / widths[0] == pytest.approx(2.0, rel=0.15)


@pytest.mark.parametrize("argv, message", [
    (["--bias-init", "narrow"], "--bias-init must be one of"),
    (["--env", "planar-reach", "--bias-init", "wide"], "no 3-D scene"),
    (["--bias-init", "wide", "--out", "x.jpg"], "--out must name a .png file"),
])
def test_show_bias_init_errors_are_one_line(cli, argv, message):
    args = [*argv] if "--out" in argv else [*argv, "--out", "x.png"]
    code, _, err = cli("show", *args)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


# --- reports and claims on the shelf ----------------------------------------------------------------------


def test_shelf_tables_have_one_row_per_method_with_intervals_and_seeds(cli, shelf_db):
    code, out, err = cli("report", "--table", "performance", "--env", "tiago-shelf", "--format", "markdown",
                         "--db", shelf_db)
    assert code == 0, err
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in out.splitlines() if line.startswith("|")]
    assert rows[0] == ["method", "Std", "average performance"]
    table = {row[0]: row[2] for row in rows[2:]}
    assert set(table) == {"PPO", "RRL", "TSB (well-informed)", "TSB (shifted)", "TSB (wide)"}
    finals = [c[-1] for c in CURVES[("tsb", "wide")]]
    assert table["TSB (wide)"] == f"{np.mean(finals):.1f} (± {t_band(finals):.1f}) [3]"
    code, out, _ = cli("report", "--table", "action-norm", "--env", "tiago-shelf", "--format", "csv",
                       "--db", shelf_db)
    header, first = out.splitlines()[:2]  # CSV: numbers in their own columns
    row = dict(zip(header.split(","), first.split(","), strict=True))
    assert code == 0 and float(row["value"]) == pytest.approx(0.6) and row["n"] == "3"
    assert float(row["ci95"]) == pytest.approx(t_band([0.5, 0.6, 0.7]))


def test_shelf_claims_read_the_stored_train_curves_bias_rows_and_bias_init(cli, shelf_db):
    code, out, err = cli("report", "--table", "claims", "--env", "tiago-shelf", "--format", "json", "--db", shelf_db)
    assert code == 0, err
    import json

    verdicts = {record["claim"]: record for record in json.loads(out)}
    assert len(verdicts) == 6
    start = next(r for text, r in verdicts.items() if text.startswith("at step 0"))
    assert start["verdict"] == NOT_ENOUGH  # 3 seeds: under the 5 a verdict needs
    assert "tsb (well-informed) n = 3 vs ppo n = 3" in start["detail"]
    offset = next(r for text, r in verdicts.items() if "offset" in text)
    assert offset["verdict"] == NOT_ENOUGH and "size of the x offset [m] n = 3" in offset["detail"]


def test_bias_offset_claim(tmp_path):
    rng = np.random.default_rng(1)

    def database(offset_of_seed, seeds=5, dims=3) -> Database:
        db = Database(str(tmp_path / f"claims{len(list(tmp_path.iterdir()))}.sqlite"))
        for seed in range(seeds):
            goals = rng.uniform(0.4, 0.9, (4, 20, dims))
            store_run(db, "tsb", seed, 90.0, [0, 90], "well-informed", bias=bias_row(goals, offset_of_seed(seed)))
        return db

    along_x = database(lambda s: [0.06 + 0.01 * s, 0.005 * (-1) ** s, 0.002])
    along_z = database(lambda s: [0.01, 0.0, 0.08 + 0.01 * s])
    few = database(lambda s: [0.06 + 0.01 * s, 0.0, 0.0], seeds=3)
    outcome = bias_offset_along_x(ClaimData("tiago-shelf", [along_x]))
    assert outcome.verdict == CONFIRMED and "size of the x offset [m] 0.08 [5]" in outcome.detail
    assert bias_offset_along_x(ClaimData("tiago-shelf", [along_z])).verdict == REFUTED
    assert bias_offset_along_x(ClaimData("tiago-shelf", [few])).verdict == NOT_ENOUGH


# --- one tiny real run, end to end ----------------------------------------------------------------------


def test_real_tsb_run_through_train_plot_and_report(cli, tmp_db, figures):
    code, _, err = cli("train", "--env", "planar-reach", "--method", "tsb", "--bias-init", "wide", "--seed", "3",
                       "--steps", "6000", "--db", tmp_db)
    assert code == 0, err
    code, _, err = cli("plot", "curves", "--env", "planar-reach", "--out", "curves.png", "--db", tmp_db)
    assert code == 0, err
    ((label, (steps, _, colour)),) = lines_of(figures[0].axes[0]).items()
    assert label == "TSB (wide) [1]" and steps.tolist() == [0, 3000] and colour == to_hex("tab:purple")
    code, _, err = cli("plot", "bias", "--env", "planar-reach", "--seed", "3", "--bias-init", "wide",
                       "--out", "bias.png", "--db", tmp_db)
    assert code == 0, err
    positions, tracking = figures[1].subfigs
    assert len(positions.axes) == 1 and len(tracking.axes) == 4  # the plane; x and y
    (row,) = ClaimData("planar-reach", [Database(tmp_db)]).bias_rows.values()
    np.testing.assert_allclose(positions.axes[0].collections[0].get_offsets()[0], row["goal"][-1][0])
    code, out, err = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "csv",
                         "--db", tmp_db)
    assert code == 0 and out.splitlines()[0].startswith("table,env,method,std,nsr,value,ci95,n"), (out, err)
    assert [line.split(",")[2] for line in out.splitlines()[1:]] == ["tsb:bias_init=wide"]


def test_reaching_tables_put_rrl_and_tsb_beside_the_taas_grid(cli, tmp_db):
    db = Database(tmp_db)
    for std in (1.0, 0.3):
        for seed in range(2):
            for method, nsr in (("taas", 0.0), ("taas", 50.0), ("rrl", None), ("tsb", None)):
                config = RunConfig("tiago-reach", method, std=std, seed=seed, steps=5000, nsr=nsr).to_config()
                db.finish_job(db.start_job(config, seed=seed), [("eval", {
                    "mode": "stochastic", "episodes": 10, "mean_return": 120.0, "performance": 10 * std + seed,
                    "success": True, "rms_action_norm": 1.0})])
    code, out, err = cli("report", "--table", "performance", "--env", "tiago-reach", "--format", "markdown",
                         "--db", tmp_db)
    assert code == 0, err
    header, _, std1, std03 = [[c.strip() for c in line.strip("|").split("|")] for line in out.splitlines()
                              if line.startswith("|")]
    assert header == ["Std / NSR", "0 %", "50 %", "RRL", "TSB (well-informed)"]
    assert std1[0] == "1" and std03[0] == "0.3"
    assert std1[-1] == f"10.5 (± {t_band([10, 11]):.1f}) [2]"
