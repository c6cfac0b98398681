"""Every claim predicate on small hand-made databases: one where it must be confirmed, one where it
must be refuted, one with data missing (taskexp.reporting.claims)."""

from __future__ import annotations

import itertools
import json
from typing import Any

import numpy as np
import pytest

from claims_helpers import add_entropy, add_runs, spread, successes
from taskexp.reporting import claims
from taskexp.reporting.claims import CONFIRMED, NOT_ENOUGH, REFUTED, UNDECIDED, ClaimData
from taskexp.reporting.runs import load_runs
from taskexp.storage import Database

N = 5  # seeds per cell: the fewest a verdict takes
STDS = (1.0, 0.3)


@pytest.fixture
def make_db(tmp_path):
    """Fresh databases: in memory (no fsync per commit: fast), or as files with ``on_disk=True``."""
    counter = itertools.count()

    def make(on_disk: bool = False) -> Database:
        return Database(str(tmp_path / f"db{next(counter)}.sqlite") if on_disk else "sqlite://")

    return make


def verdict(check, db: Database, env: str):
    outcome = check(ClaimData(env, [db]))
    return outcome.verdict, outcome.detail


def nsr_grid(db, env, metric: str, values: dict[float, float], sd: float = 1.0, n: int = N, stds=STDS,
             physics: str | None = None):
    """TAAS runs at every Std for the NSR → centre of ``metric`` given (on ``physics``: as ``add_runs``)."""
    for std, (nsr, centre) in itertools.product(stds, values.items()):
        if metric == "success":
            add_runs(db, env, "taas", std, nsr, success=successes(round(centre * n), n), physics=physics)
        else:
            metrics: dict[str, Any] = {metric: spread(centre, n, sd)}
            add_runs(db, env, "taas", std, nsr, physics=physics, **metrics)


# --- entropy claims (planar) ---------------------------------------------------------------------


@pytest.mark.parametrize("check", [claims.power_zero_maximises_local_entropy, claims.power_zero_is_the_peak])
def test_power_zero_maximises_local_entropy(make_db, check):
    good, bad, old = make_db(), make_db(), make_db()
    for norm in (0.5, 2.0):
        add_entropy(good, "planar-reach", "joint", norm, -3.0 + norm, 0.05, norm_scaling=None)
        for power, h in ((-1.0, -3.1), (0.0, -2.3), (1.0, -2.7)):
            add_entropy(good, "planar-reach", "jacobian", norm, h + norm, 0.05, power=power)
            add_entropy(bad, "planar-reach", "jacobian", norm, (-2.0 if power == 1.0 else h) + norm, 0.05, power=power)
            add_entropy(old, "planar-reach", "jacobian", norm, h, 0.05, power=power, norm_scaling=None)  # per-config
    assert verdict(check, good, "planar-reach")[0] == CONFIRMED
    result, detail = verdict(check, bad, "planar-reach")
    assert result == REFUTED and "p = 1" in detail
    result, detail = verdict(check, old, "planar-reach")  # rows without the option were scaled per configuration
    assert result == NOT_ENOUGH and "norm scaling mean" in detail


def test_inverse_below_joint(make_db):
    check = claims.inverse_below_joint
    good, bad, missing = make_db(), make_db(), make_db()
    for db, joint, inverse in ((good, -3.0, -3.1), (bad, -3.1, -3.0)):
        add_entropy(db, "planar-reach", "joint", 0.5, joint, 0.02, norm_scaling=None)
        add_entropy(db, "planar-reach", "jacobian", 0.5, inverse, 0.01, power=-1.0)
    add_entropy(missing, "planar-reach", "joint", 0.5, -3.0, 0.02, norm_scaling=None)
    assert verdict(check, good, "planar-reach")[0] == CONFIRMED
    assert verdict(check, bad, "planar-reach")[0] == REFUTED
    assert verdict(check, missing, "planar-reach")[0] == NOT_ENOUGH


@pytest.mark.parametrize("check", [claims.nsr_raises_entropy, claims.nsr_saturates])
def test_nsr_entropy_claims(make_db, check):
    good, bad, missing = make_db(), make_db(), make_db()
    for scope, offset in (("local", -1.0), ("global", 4.0)):
        for nsr, h in ((0.0, 0.0), (50.0, 0.4), (90.0, 0.7), (100.0, 0.72)):
            add_entropy(good, "planar-reach", "taas", 4.0, offset + h, 0.05, nsr=nsr, scope=scope, norm_scaling=None)
        for nsr, h in ((0.0, 0.7), (50.0, 0.4), (90.0, 0.0), (100.0, 1.0)):  # falls to 90 %, jumps at 100 %
            add_entropy(bad, "planar-reach", "taas", 4.0, offset + h, 0.05, nsr=nsr, scope=scope, norm_scaling=None)
        add_entropy(missing, "planar-reach", "taas", 4.0, offset, 0.05, nsr=0.0, scope=scope, norm_scaling=None)
    assert verdict(check, good, "planar-reach")[0] == CONFIRMED
    assert verdict(check, bad, "planar-reach")[0] == REFUTED
    result, detail = verdict(check, missing, "planar-reach")
    assert result == NOT_ENOUGH and "stored" in detail


# --- learning claims on the NSR grid (planar and TIAGo) ------------------------------------------


GRID_CLAIMS = [
    # (check, env, metric, confirming centres, refuting centres)
    (claims.nsr_success_at_least_joint, "planar-reach", "success",
     {0.0: 3 / 5, 50.0: 4 / 5, 100.0: 3 / 5}, {0.0: 1.0, 50.0: 0.0, 100.0: 1.0}),
    (claims.nsr90_performs_below, "planar-reach", "performance",
     {50.0: 90.0, 90.0: 80.0, 100.0: 90.0}, {50.0: 80.0, 90.0: 90.0, 100.0: 90.0}),
    (claims.nsr_lowers_action_norm, "planar-reach", "norm",
     {0.0: 1.0, 50.0: 0.8, 90.0: 0.7}, {0.0: 0.7, 50.0: 0.8, 90.0: 0.8}),
    (claims._raised_norms, "planar-reach", "norm",
     {0.0: 1.0, 50.0: 0.9, 90.0: 0.8, 100.0: 1.3}, {0.0: 1.0, 50.0: 0.9, 90.0: 0.8, 100.0: 0.5}),
    (claims.tiago_nsr90_success_below, "tiago-reach", "success",
     {0.0: 1.0, 50.0: 1.0, 90.0: 0.0, 100.0: 1.0}, {0.0: 0.0, 50.0: 1.0, 90.0: 1.0, 100.0: 1.0}),
    (claims.tiago_nsr90_performs_lowest, "tiago-reach", "performance",
     {0.0: 60.0, 50.0: 70.0, 90.0: 10.0, 100.0: 60.0}, {0.0: 10.0, 50.0: 70.0, 90.0: 60.0, 100.0: 60.0}),
    (claims.tiago_nsr50_beats_joint, "tiago-reach", "success", {0.0: 0.0, 50.0: 1.0}, {0.0: 1.0, 50.0: 0.0}),
    (claims.tiago_nsr50_lowers_norm, "tiago-reach", "norm", {0.0: 2.3, 50.0: 1.7}, {0.0: 1.7, 50.0: 2.3}),
    (claims._raised_norms, "tiago-reach", "norm",
     {0.0: 2.3, 50.0: 1.7, 90.0: 2.2, 100.0: 5.7}, {0.0: 2.3, 50.0: 1.7, 90.0: 2.2, 100.0: 1.0}),
]


@pytest.mark.parametrize("check,env,metric,confirming,refuting", GRID_CLAIMS,
                         ids=[f"{c[1]}:{c[0].__name__}" for c in GRID_CLAIMS])
def test_grid_claims(make_db, check, env, metric, confirming, refuting):
    good, bad, few = make_db(), make_db(), make_db()
    sd = 0.05 if metric == "norm" else 2.0
    nsr_grid(good, env, metric, confirming, sd)
    nsr_grid(bad, env, metric, refuting, sd)
    nsr_grid(few, env, metric, confirming, sd, n=3)  # three seeds per cell: under the five needed
    assert verdict(check, good, env)[0] == CONFIRMED
    assert verdict(check, bad, env)[0] == REFUTED
    result, detail = verdict(check, few, env)
    assert result == NOT_ENOUGH and "need n ≥ 5" in detail
    result, detail = verdict(check, make_db(), env)
    assert result == NOT_ENOUGH and "no TAAS runs" in detail


@pytest.mark.parametrize("check,env,metric,confirming,refuting", GRID_CLAIMS[-5:],
                         ids=[c[0].__name__ for c in GRID_CLAIMS[-5:]])
def test_grid_claims_on_mujoco_runs(make_db, check, env, metric, confirming, refuting):
    """Runs on another physics engine are cells of their own (``Cell.physics``): the claims find them."""
    good, bad = make_db(), make_db()
    sd = 0.05 if metric == "norm" else 2.0
    nsr_grid(good, "tiago-reach-v1", metric, confirming, sd, physics="mujoco")
    nsr_grid(bad, "tiago-reach-v1", metric, refuting, sd, physics="mujoco")
    assert check(ClaimData("tiago-reach-v1", [good], physics="mujoco")).verdict == CONFIRMED
    assert check(ClaimData("tiago-reach-v1", [bad], physics="mujoco")).verdict == REFUTED
    assert check(ClaimData("tiago-reach-v1", [good])).verdict == NOT_ENOUGH  # PyBullet: no cells


def test_runs_of_two_physics_engines_are_judged_apart(cli, make_db):
    """A database with runs on both engines: each engine's claims on its own cells, named by the engine."""
    db = make_db(on_disk=True)
    nsr_grid(db, "tiago-reach", "performance", {0.0: 60.0, 50.0: 60.0, 90.0: 10.0, 100.0: 60.0})
    nsr_grid(db, "tiago-reach", "performance", {0.0: 10.0, 50.0: 60.0, 90.0: 60.0, 100.0: 60.0}, physics="mujoco")
    assert verdict(claims.tiago_nsr90_performs_lowest, db, "tiago-reach")[0] == CONFIRMED  # PyBullet's cells only
    mujoco = ClaimData("tiago-reach", [db], physics="mujoco")
    assert claims.tiago_nsr90_performs_lowest(mujoco).verdict == REFUTED
    code, out, err = cli("report", "--table", "claims", "--env", "tiago-reach", "--format", "json", "--db", db.url)
    assert code == 0, err
    records = {r["claim"]: r["verdict"] for r in json.loads(out)}
    lowest = "90 % NSR has the lowest performance of 0, 50, 90 and 100 % NSR at every Std"
    assert records[f"{lowest} [pybullet]"] == CONFIRMED and records[f"{lowest} [mujoco]"] == REFUTED
    assert len(records) == 2 * len([c for c in claims.CLAIMS if c.env == "tiago-reach"])


def test_claims_of_each_engine_read_the_runs_once(make_db, monkeypatch):
    db = make_db()
    nsr_grid(db, "tiago-reach", "performance", {0.0: 60.0, 90.0: 10.0})
    nsr_grid(db, "tiago-reach", "performance", {0.0: 60.0, 90.0: 10.0}, physics="mujoco")
    reads = []
    monkeypatch.setattr(claims, "load_runs", lambda *args: reads.append(args) or load_runs(*args))
    report = claims.claims_report("tiago-reach", [db])
    assert len(report.records) == 2 * len([c for c in claims.CLAIMS if c.env == "tiago-reach"])
    assert len(reads) == 1  # one database, read once for both engines' claims


def test_within_noise_is_undecided(make_db):
    db = make_db()
    nsr_grid(db, "planar-reach", "performance", {50.0: 85.0, 90.0: 84.5, 100.0: 85.0}, sd=5.0)
    result, detail = verdict(claims.nsr90_performs_below, db, "planar-reach")
    assert result == UNDECIDED and "within noise" in detail  # every cell has its seeds: undecided, not "no data"


@pytest.mark.parametrize("env", ["planar-reach", "tiago-reach"])
def test_nsr999_does_not_learn(make_db, env):
    good, bad, missing = make_db(), make_db(), make_db()
    for std in STDS:
        add_runs(good, env, "taas", std, 99.9, success=successes(0, N))
        add_runs(bad, env, "taas", std, 99.9, success=successes(1 if std == 0.3 else 0, N))
        add_runs(missing, env, "taas", std, 0.0, success=successes(N, N))
    check = claims._does_not_learn
    assert verdict(check, good, env) == (CONFIRMED, "Std 1: 0 of 5 successful; Std 0.3: 0 of 5 successful")
    assert verdict(check, bad, env)[0] == REFUTED
    result, detail = verdict(check, missing, env)
    assert result == NOT_ENOUGH and "no NSR 99.9 % runs" in detail and "0.7" in detail  # names the thesis' Stds


def test_no_full_success_on_tiago(make_db):
    good, bad, within_noise, few = make_db(), make_db(), make_db(), make_db()
    nsr_grid(good, "tiago-reach", "success", {0.0: 3 / 5, 50.0: 4 / 5})
    nsr_grid(bad, "tiago-reach", "success", {0.0: 3 / 5})
    nsr_grid(bad, "tiago-reach", "success", {50.0: 1.0}, n=109, stds=(1.0,))  # 0.973**109 = 0.049 < α
    nsr_grid(within_noise, "tiago-reach", "success", {0.0: 3 / 5})
    nsr_grid(within_noise, "tiago-reach", "success", {50.0: 1.0}, n=108, stds=(1.0,))  # 0.973**108 = 0.050: not < α
    nsr_grid(few, "tiago-reach", "success", {0.0: 1.0}, n=3)
    assert verdict(claims.no_full_success, good, "tiago-reach")[0] == CONFIRMED
    assert verdict(claims.no_full_success, bad, "tiago-reach")[0] == REFUTED
    result, detail = verdict(claims.no_full_success, within_noise, "tiago-reach")
    assert result == UNDECIDED and "no failed seed, within noise" in detail
    assert verdict(claims.no_full_success, few, "tiago-reach")[0] == NOT_ENOUGH


def test_all_success_rate_is_where_25_trials_all_succeed_as_often_as_not():
    assert abs(claims.ALL_SUCCESS_RATE ** claims.THESIS_TRIALS - 0.5) < 1e-12
    assert claims.ALL_SUCCESS_RATE ** 109 < 0.05 < claims.ALL_SUCCESS_RATE ** 108


# --- chapter 5: the shelf ------------------------------------------------------------------------


STEPS = np.arange(0, 3_000_001, 10_000, dtype=float)


def ramp(start: float, end: float, at: float, plateau: float) -> np.ndarray:
    """A learning curve: ``start`` at step 0, linear to ``end`` at step ``at``, then ``plateau``."""
    rising = start + (end - start) * np.minimum(STEPS / at, 1.0)
    return np.where(at >= STEPS, rising, plateau)


def shelf(db, method, final, initial, bias_init=None, n=N, curve=None):
    curve = np.full(STEPS.size, float(initial)) if curve is None else curve
    curves = [(STEPS, np.concatenate([[initial + 0.1 * seed], curve[1:] + 0.1 * seed])) for seed in range(n)]
    add_runs(db, "tiago-shelf", method, 1.0, None, performance=spread(final, n, 2.0), curves=curves,
             bias_init=bias_init)


def test_tsb_ends_above_baselines(make_db):
    check = claims.tsb_ends_above_baselines
    good, bad, missing = make_db(), make_db(), make_db()
    for db, tsb in ((good, 150.0), (bad, 80.0), (missing, 150.0)):
        shelf(db, "tsb", tsb, 20.0, "well-informed")
        shelf(db, "ppo", 10.0, 0.0)
        if db is not missing:
            shelf(db, "rrl", 100.0, 60.0)
    assert verdict(check, good, "tiago-shelf")[0] == CONFIRMED
    assert verdict(check, bad, "tiago-shelf")[0] == REFUTED
    result, detail = verdict(check, missing, "tiago-shelf")
    assert result == NOT_ENOUGH and "vs RRL" in detail


def test_tsb_overtakes_rrl_near_750k_steps(make_db):
    check = claims.tsb_overtakes_rrl
    rrl = np.full(STEPS.size, 100.0)
    good, late, never, few = make_db(), make_db(), make_db(), make_db()
    shelf(good, "tsb", 150.0, 20.0, "well-informed", curve=ramp(20.0, 150.0, 1.3e6, 150.0))  # crosses 100 at 0.8 M
    shelf(late, "tsb", 150.0, 20.0, "well-informed", curve=ramp(20.0, 110.0, 2.6e6, 110.0))  # crosses at ≈ 2.3 M
    shelf(never, "tsb", 90.0, 20.0, "well-informed", curve=ramp(20.0, 90.0, 1.0e6, 90.0))
    shelf(few, "tsb", 150.0, 20.0, "well-informed", n=3, curve=ramp(20.0, 150.0, 1.3e6, 150.0))
    for db in (good, late, never, few):
        shelf(db, "rrl", 100.0, 100.0, curve=rrl)
    result, detail = verdict(check, good, "tiago-shelf")
    assert result == CONFIRMED and "from step 8" in detail
    assert verdict(check, late, "tiago-shelf")[0] == REFUTED
    assert verdict(check, never, "tiago-shelf")[0] == REFUTED
    assert verdict(check, few, "tiago-shelf")[0] == NOT_ENOUGH


@pytest.mark.parametrize(("last_point", "judged"), [(990_000.0, True), (980_000.0, False)])
def test_tsb_overtakes_rrl_needs_curves_through_one_million_steps(make_db, last_point, judged):
    """A 1 M-step run's last train_curve point is at 990 k (its rollout covers 990 k–1 M): judged;
    curves that stop one update earlier cover only 990 k steps: not enough data."""
    check = claims.tsb_overtakes_rrl
    db = make_db()
    steps = np.arange(0.0, last_point + 1.0, 10_000.0)
    tsb = np.clip(20.0 + steps / 5_000.0, None, 150.0)  # above RRL (100) from 410 k on: refuted when judged
    for method, bias_init, curve in (("tsb", "well-informed", tsb), ("rrl", None, np.full(steps.size, 100.0))):
        add_runs(db, "tiago-shelf", method, 1.0, None, performance=spread(100.0, N), bias_init=bias_init,
                 curves=[(steps, curve + 0.1 * seed) for seed in range(N)])
    result, detail = verdict(check, db, "tiago-shelf")
    if judged:
        assert result == REFUTED and "from step 410,000" in detail
    else:
        assert result == NOT_ENOUGH and "cover 990,000 steps" in detail


def test_initial_ordering(make_db):
    check = claims.initial_ordering
    good, bad, missing = make_db(), make_db(), make_db()
    for db, (ppo, tsb, rrl) in ((good, (0.0, 20.0, 60.0)), (bad, (30.0, 20.0, 60.0))):
        shelf(db, "ppo", 10.0, ppo)
        shelf(db, "tsb", 150.0, tsb, "well-informed")
        shelf(db, "rrl", 100.0, rrl)
    add_runs(missing, "tiago-shelf", "ppo", 1.0, None, performance=spread(10.0, N))  # no train_curve rows
    assert verdict(check, good, "tiago-shelf")[0] == CONFIRMED
    assert verdict(check, bad, "tiago-shelf")[0] == REFUTED
    assert verdict(check, missing, "tiago-shelf")[0] == NOT_ENOUGH


@pytest.mark.parametrize("check", [claims.robust_to_bias_init, claims.suboptimal_start_lower])
def test_bias_initialisation_claims(make_db, check):
    good, bad, few = make_db(), make_db(), make_db()
    for db, n in ((good, N), (bad, N), (few, 3)):
        shelf(db, "tsb", 150.0, 20.0, "well-informed", n=n)
    for init in ("shifted", "wide"):
        shelf(good, "tsb", 150.0, 5.0, init)  # same end, lower start
        shelf(bad, "tsb", 60.0 if init == "shifted" else 150.0, 40.0, init)  # lower end, higher start
        shelf(few, "tsb", 150.0, 5.0, init, n=3)
    assert verdict(check, good, "tiago-shelf")[0] == CONFIRMED
    assert verdict(check, bad, "tiago-shelf")[0] == REFUTED
    assert verdict(check, few, "tiago-shelf")[0] == NOT_ENOUGH


# --- the registry and the report -------------------------------------------------------------------


def test_every_claim_has_a_source_with_a_line_and_a_quote():
    assert {c.env for c in claims.CLAIMS} == {"planar-reach", "tiago-reach", "tiago-shelf"}
    for item in claims.CLAIMS:
        assert item.source.startswith("§") and "L" in item.source and "“" in item.source, item.text
        assert item.statistic and item.text
    assert len([c for c in claims.CLAIMS if c.env == "tiago-shelf"]) >= 4


def test_claims_report_json_and_errors(cli, make_db, tmp_path):
    db = make_db(on_disk=True)
    nsr_grid(db, "planar-reach", "performance", {50.0: 90.0, 90.0: 80.0, 100.0: 90.0}, stds=(1.0,))
    code, out, err = cli("report", "--table", "claims", "--env", "planar-reach", "--format", "json", "--db", db.url)
    assert code == 0, err
    records = json.loads(out)
    assert len(records) == len([c for c in claims.CLAIMS if c.env == "planar-reach"])
    for record in records:
        assert set(record) == {"claim", "source", "statistic", "verdict", "detail"}
        assert record["verdict"] in (CONFIRMED, REFUTED, UNDECIDED, NOT_ENOUGH)
    by_claim = {r["claim"]: r["verdict"] for r in records}
    assert by_claim["90 % NSR performs below 50 % and 100 % NSR at every Std"] == CONFIRMED
    assert "claims:" in err  # the counts go to standard error with JSON
    code, out, err = cli("report", "--table", "claims", "--env", "planar-reach", "--format", "markdown",
                         "--db", db.url, "--db", make_db(on_disk=True).url)  # several databases may be read
    assert code == 0 and "| claim | verdict |" in out
    code, _, err = cli("report", "--table", "success", "--env", "planar-reach", "--db", db.url, "--db", db.url)
    assert code == 2 and "only --table claims" in err


def test_claims_of_another_task(cli, make_db):
    """``--claims-of``: the thesis' TIAGo-reaching claims checked on another arm's runs."""
    db = make_db(on_disk=True)
    nsr_grid(db, "reach[panda]", "performance", {0.0: 60.0, 50.0: 70.0, 90.0: 10.0, 100.0: 60.0}, sd=2.0,
             physics="mujoco")
    base = ("report", "--table", "claims", "--env", "reach", "--robot", "panda", "--db", db.url)
    code, _, err = cli(*base)
    assert code == 2 and "no claims of the thesis are registered for reach[panda]" in err and "--claims-of" in err
    code, out, err = cli(*base, "--claims-of", "tiago-reach", "--format", "json")
    assert code == 0, err
    records = {r["claim"]: r["verdict"] for r in json.loads(out)}
    assert len(records) == len([c for c in claims.CLAIMS if c.env == "tiago-reach"])
    assert records["90 % NSR has the lowest performance of 0, 50, 90 and 100 % NSR at every Std"] == CONFIRMED
    code, out, _ = cli(*base, "--claims-of", "tiago-reach", "--format", "markdown")
    assert code == 0 and "reach[panda]: the thesis' claims about tiago-reach checked" in out
    code, _, err = cli(*base, "--claims-of", "nowhere")
    assert code == 2 and "for --claims-of nowhere; choose one of: planar-reach, tiago-reach, tiago-shelf" in err
    code, _, err = cli("report", "--table", "success", "--env", "reach", "--robot", "panda", "--claims-of",
                       "tiago-reach", "--db", db.url)
    assert code == 2 and "--claims-of applies to --table claims, not success" in err
