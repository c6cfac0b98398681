"""Colored noise as an entropy measurement (issue 18): ``taskexp entropy --method colored --beta B``.

Locally, colored noise is white noise at the same per-step variance; globally (over an episode) its entropy
grows with β, measured (histogram) and in closed form (the linearised end-effector displacement). The stored
keys of the committed entropy databases are unchanged. docs/entropy.md § "Colored noise".
"""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from taskexp.errors import ConfigError
from taskexp.exploration.colored import summed_variance
from taskexp.exploration.gaussian import fitted_gaussian_entropy
from taskexp.exploration.measure import EntropySpec, episode_displacement_entropy, make_noise, measure, rollouts
from taskexp.robots import load
from taskexp.storage.provenance import config_key

REPRODUCTION = Path(__file__).resolve().parent.parent / "results" / "reproduction"


@pytest.fixture(scope="module")
def planar():
    return load("planar4")


def _spec(method, scope, beta=None, norm=4.0, configs=100, samples=None, horizon=300, seed=0):
    samples = samples or (100 if scope == "local" else 3)
    horizon = horizon if scope == "global" or method == "colored" else None
    return EntropySpec("planar-reach", method, None, None, scope, norm, configs, samples, seed, horizon,
                       400 if scope == "global" else None, beta=beta)


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_local_entropy_of_colored_noise_is_that_of_white_noise_at_the_same_variance(planar, beta):
    """Every step of a colored sequence is N(0, σ²): the local row equals joint-space sampling's.

    Same configurations (same seed), so the difference of the two means is paired: the fitted entropy of S = 100
    points in 2-D has a standard deviation of about √(d/2S) = 0.1 per configuration, the difference of two means
    over C = 100 about 0.014, and 0.075 is ~5 of those. The generator without its variance correction would be
    off by (m/2)·log 1.305 = 0.27 nats at β = 2 (T = 300).
    """
    joint, colored = measure(_spec("joint", "local"), planar), measure(_spec("colored", "local", beta), planar)
    assert colored.analytic == pytest.approx(joint.analytic, abs=1e-12)  # Δt² σ² J Jᵀ for both
    assert abs(colored.entropy - joint.entropy) < 0.075
    assert colored.rms_action_norm == pytest.approx(joint.rms_action_norm, rel=0.02)


def test_global_entropy_of_colored_noise_grows_with_beta(planar):
    """Histogram entropy per start (3 trajectories × 300 steps, 100 starts, 400 cells): white colored noise is
    joint sampling in law, pink and red spread further; the closed form grows by (m/2) log(V_β(T)/T)."""
    joint = measure(_spec("joint", "global"), planar)
    rows = {beta: measure(_spec("colored", "global", beta), planar) for beta in (0.0, 1.0, 2.0)}
    assert joint.analytic is None and all(row.analytic is not None for row in rows.values())
    assert abs(rows[0.0].entropy - joint.entropy) <= rows[0.0].ci95 + joint.ci95
    assert rows[1.0].entropy - rows[0.0].entropy > rows[1.0].ci95 + rows[0.0].ci95
    assert rows[2.0].entropy - rows[1.0].entropy > rows[2.0].ci95 + rows[1.0].ci95
    assert all(0 < row.entropy < math.log(400) for row in rows.values())
    for beta in (1.0, 2.0):  # m = 2: (m/2) log(V_β/T) nats above white noise
        assert rows[beta].analytic - rows[0.0].analytic == pytest.approx(math.log(summed_variance(beta, 300) / 300))


@pytest.mark.parametrize("beta", [0.0, 2.0])
def test_episode_displacement_entropy_matches_sampled_displacements_for_small_steps(planar, beta):
    """``x_T − x_0`` over an episode of 50 steps at E‖u‖² = 1e-4 (nearly linear, nothing clipped): the Gaussian
    fitted to 4,000 rollouts per start has the closed-form entropy H(N(0, Δt² σ² V_β(T) J Jᵀ)).

    Standard deviation of a fitted 2-D entropy from 4,000 points: √(d/2S) ≈ 0.016 per start; mean over 4
    starts ≈ 0.008, so 0.04 is 5 of them.
    """
    spec = _spec("colored", "global", beta, norm=1e-4, configs=4, samples=4000, horizon=50, seed=3)
    starts, positions, _ = rollouts(spec, planar)
    displacement = positions[-1] - planar.fk(starts)[:, None, :]  # (C, S, m)
    jacobian = planar.jacobian(starts)
    closed = episode_displacement_entropy(make_noise(spec, planar, jacobian), planar, jacobian)
    assert np.mean(fitted_gaussian_entropy(displacement)) == pytest.approx(np.mean(closed), abs=0.04)


def test_colored_spec_is_checked_and_stores_beta_only_where_set():
    colored = _spec("colored", "local", 1)
    assert colored.beta == 1.0 and colored.to_config()["beta"] == 1.0 and colored.horizon == 300
    assert "beta" not in _spec("joint", "local").to_config()
    assert config_key(_spec("colored", "local", 0.0).to_config()) != config_key(colored.to_config())
    for changes, field in [
        (dict(method="colored", beta=None, horizon=50), "beta"), (dict(method="colored", beta=2.5, horizon=50), "beta"),
        (dict(method="joint", beta=1.0), "beta"), (dict(method="colored", beta=1.0, power=0.0, horizon=50), "power"),
        (dict(method="colored", beta=1.0, horizon=None), "horizon"),
        (dict(method="joint", horizon=300), "horizon"),
    ]:
        base = dict(env="planar-reach", method="joint", power=None, nsr=None, scope="local", norm=1.0, configs=5,
                    samples=5, seed=0)
        with pytest.raises(ConfigError) as caught:
            EntropySpec(**{**base, **changes})
        assert caught.value.field == field and "\n" not in str(caught.value)
    with pytest.raises(ConfigError, match="end-effector positions"):  # C·S·horizon noise steps at most 10⁷
        _spec("colored", "local", 1.0, configs=1000, samples=100, horizon=300)


@pytest.mark.parametrize("database", ["entropy", "entropy_arms"])
def test_stored_entropy_jobs_keep_their_keys(database):
    """Every entropy job of the committed databases is found again by the configuration it describes (Jacobian
    rows stored before ``norm_scaling`` existed are per-configuration rows that no new spec reproduces;
    docs/entropy.md § "Database")."""
    connection = sqlite3.connect(f"file:{REPRODUCTION / database}.sqlite?mode=ro&immutable=1", uri=True)
    try:
        rows = connection.execute("SELECT key, config FROM jobs WHERE kind = 'entropy'").fetchall()
    finally:
        connection.close()
    configs = [(key, json.loads(text)) for key, text in rows]
    current = [(key, c) for key, c in configs if c["method"] != "jacobian" or "norm_scaling" in c]
    assert current
    changed = [c for key, c in current
               if config_key(EntropySpec(**{k: v for k, v in c.items() if k != "kind"}).to_config()) != key]
    assert not changed


def test_cli_measures_colored_rows_beside_the_joint_baseline_and_reports_them(cli, tmp_db):
    argv = ("entropy", "--method", "colored", "--beta", "0,2", "--scope", "global", "--configs", "6", "--samples",
            "2", "--horizon", "40", "--db", tmp_db)
    code, out, err = cli(*argv, "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert [(r["method"], r.get("beta")) for r in rows] == [("joint", None), ("colored", 0.0), ("colored", 2.0)]
    assert "beta" not in rows[0] and rows[0]["norm"] == rows[1]["norm"] == 4.0  # E‖u‖² = n·std², std 1
    code, again, err = cli(*argv)
    assert code == 0 and "3 reused" in err and "β" in again
    code, out, err = cli("report", "--table", "entropy", "--format", "markdown", "--db", tmp_db)
    assert code == 0, err
    assert "| β |" in out.replace("  ", " ") or " β " in out
    assert "‡" in out and "displacement" in out + err


@pytest.mark.parametrize(("argv", "message"), [
    (["--beta", "3"], "--beta must be a number in [0, 2]"),
    (["--power", "0", "--beta", "1"], "give either --power or --beta, not both"),
    (["--method", "taas", "--beta", "1"], "--beta does not apply to --method taas"),
    (["--method", "taas"], "--method taas needs --nsr"),
    (["--method", "pink"], "--method must be one of jacobian, taas, colored"),
    (["--power", "21"], "--power must be a number in [-20, 20]"),
])
def test_bad_colored_options_are_refused_in_one_line(cli, tmp_db, argv, message):
    code, _, err = cli("entropy", *argv, "--configs", "5", "--samples", "5", "--db", tmp_db)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
