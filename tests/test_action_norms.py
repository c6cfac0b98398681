"""Every candidate definition of the thesis' action norm (issue 19, docs/action_norm.md): the statistics, closed
forms on a policy of known mean and std, the stored ``rms_action_norm`` reproduced, the CLI and the report."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
import torch

from taskexp.agents.action_norms import CANDIDATES, STORED_CANDIDATE, ActionTrace, statistics, \
    zero_mean_gaussian_mean_norm, zero_mean_gaussian_rms
from taskexp.agents.config import RunConfig
from taskexp.storage import Database
from jobs_helpers import rows_of

RUN = ["--env", "planar-reach", "--std", "0.7", "--steps", "3000"]


def test_closed_forms_of_a_zero_mean_gaussian():
    assert zero_mean_gaussian_rms(4, 0.5) == pytest.approx(1.0)
    # chi distribution: E‖u‖ = σ·√2·Γ(5/2)/Γ(2) = σ·3√(2π)/4 for n = 4; E|u| = σ·√(2/π) for n = 1
    assert zero_mean_gaussian_mean_norm(4, 1.0) == pytest.approx(3 * math.sqrt(2 * math.pi) / 4)
    assert zero_mean_gaussian_mean_norm(1, 2.0) == pytest.approx(2 * math.sqrt(2 / math.pi))
    samples = np.random.default_rng(0).normal(0, 0.3, (200, 500, 4))
    found = statistics(samples)
    assert found["rms"] == pytest.approx(zero_mean_gaussian_rms(4, 0.3), rel=5e-3)
    assert found["mean"] == pytest.approx(zero_mean_gaussian_mean_norm(4, 0.3), rel=5e-3)
    assert found["ms"] == pytest.approx(4 * 0.3**2, rel=1e-2)


def test_the_statistics_tell_the_definitions_apart():
    # episode 0: ‖u‖ = 3 at both steps; episode 1: ‖u‖ = 0 then 4
    actions = np.array([[[3.0, 0.0], [0.0, 3.0]], [[0.0, 0.0], [4.0, 0.0]]])
    found = statistics(actions)
    assert found["ms"] == pytest.approx((9 + 9 + 0 + 16) / 4)
    assert found["rms"] == pytest.approx(math.sqrt(34 / 4))
    assert found["mean"] == pytest.approx((3 + 3 + 0 + 4) / 4)
    assert found["episode_rms"] == pytest.approx((3 + math.sqrt(8)) / 2)
    with pytest.raises(ValueError, match="episodes, steps, n"):
        statistics(np.zeros((2, 3)))


def test_a_trace_orders_steps_into_episodes_round_by_round():
    trace = ActionTrace(copies=2, horizon=3)
    for round_ in range(2):
        for t in range(3):  # copy c of round r at step t holds the value 100 r + 10 c + t
            trace.sent.append(np.array([[100 * round_ + t], [100 * round_ + 10 + t]], dtype=np.float32))
    episodes = trace.streams()["sent"]
    assert episodes.shape == (4, 3, 1)
    assert episodes[:, :, 0].tolist() == [[0, 1, 2], [10, 11, 12], [100, 101, 102], [110, 111, 112]]
    assert trace.streams()["unclipped"] is None


def _trained(cli, db: str, method: str, trainer: str, seed: int = 1) -> int:
    options = ["--nsr", "50"] if method == "taas" else []
    code, _, err = cli("train", *RUN, "--method", method, *options, "--seed", seed, "--trainer", trainer, "--db", db)
    assert code == 0, err
    return max(job.id for job in Database(db).jobs(kind="train"))


@pytest.mark.parametrize(("method", "trainer"), [("ppo", "batched"), ("taas", "sb3")])
def test_the_stored_rms_action_norm_is_the_matching_candidate(cli, tmp_db_path, method, trainer):
    db = str(tmp_db_path)
    job_id = _trained(cli, db, method, trainer)
    code, out, err = cli("evaluate", "--action-norms", "--job", job_id, "--db", db, "--json")
    assert code == 0, err
    row = json.loads(out)
    stored = {r["mode"]: r for r in rows_of(Database(db), job_id)["eval"]}
    if trainer == "batched":  # a run trained alone: bit for bit
        assert row[STORED_CANDIDATE] == stored["stochastic"]["rms_action_norm"]
        assert row["deterministic_clipped_rms"] == stored["deterministic"]["rms_action_norm"]
    else:  # SB3's evaluation takes one mean over all steps: the same squares summed in another order
        assert row[STORED_CANDIDATE] == pytest.approx(stored["stochastic"]["rms_action_norm"], rel=1e-12)
        assert row["deterministic_clipped_rms"] == pytest.approx(stored["deterministic"]["rms_action_norm"],
                                                                 rel=1e-12)
    for mode in ("stochastic", "deterministic"):  # the evaluations themselves are the trainer's, exactly
        assert row[f"{mode}_rms_action_norm"] == stored[mode]["rms_action_norm"]
        assert row[f"{mode}_performance"] == stored[mode]["performance"]
    assert all(row[name] is not None and row[name] > 0 for name in CANDIDATES)
    assert row["stochastic_unclipped_rms"] >= row[STORED_CANDIDATE]  # clipping only shrinks
    assert row["deterministic_unclipped_rms"] >= row["deterministic_clipped_rms"]
    (job,) = Database(db).jobs(kind="action_norms")
    assert job.config["kind"] == "action_norms" and job.config["seed"] == 1 + 1_000_003
    assert json.loads(cli("evaluate", "--action-norms", "--job", job_id, "--db", db, "--json")[1])["reused"]


def _policy_of_known_distribution(cli, db: str, mean: list[float], std: float) -> tuple[RunConfig, bytes]:
    """A batched PPO policy whose mean action is ``mean`` in every state (last layer zero, bias ``mean``) and whose
    std is ``std`` on every joint."""
    from taskexp.agents.policies import read_state_dict

    job_id = _trained(cli, db, "ppo", "batched")
    database = Database(db)
    job = database.job(job_id)
    assert job is not None and database.artifacts is not None
    policy = rows_of(database, job_id)["policy"][0]
    state = read_state_dict(database.artifacts.get(policy["sha256"]))
    state["action_net.weight"] = torch.zeros_like(state["action_net.weight"])
    state["action_net.bias"] = torch.tensor(mean, dtype=state["action_net.bias"].dtype)
    state["log_std"] = torch.full_like(state["log_std"], math.log(std))
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return RunConfig.from_config(job.config), buffer.getvalue()


def test_a_policy_of_known_mean_and_std_gives_the_closed_forms(cli, tmp_db_path):
    from taskexp.jobs.action_norms import measure_stored

    mean, std = [0.3, -0.2, 0.1, 0.0], 0.5
    config, blob = _policy_of_known_distribution(cli, str(tmp_db_path), mean, std)
    found = measure_stored(config, blob, "batched-state-dict", 10, 7)
    values = found.values
    norm = math.sqrt(sum(m * m for m in mean))
    # the mean action is the same in every state: deterministic and mean-action streams are ‖μ‖ (float32 μ)
    for name in ("deterministic_clipped", "deterministic_unclipped", "stochastic_mean_action"):
        for statistic in ("rms", "mean", "episode_rms"):
            assert values[f"{name}_{statistic}"] == pytest.approx(norm, rel=1e-6)
    # E‖u‖² = ‖μ‖² + nσ² (3,000 draws of 4 joints: within 4 %); the noise alone √n σ
    assert values["stochastic_unclipped_ms"] == pytest.approx(norm**2 + 4 * std**2, rel=0.04)
    assert found.noise_rms == pytest.approx(zero_mean_gaussian_rms(4, std), rel=0.04)
    assert values["stochastic_clipped_rms"] == values["stochastic_unclipped_rms"]  # |u_i| < π: nothing clipped
    assert found.learned_stds == {"std": pytest.approx([std] * 4)}
    # zero mean: E‖u‖ is the chi mean; a wide std is clipped to the box ±π
    config, blob = _policy_of_known_distribution(cli, str(tmp_db_path), [0.0] * 4, 4.0)
    wide = measure_stored(config, blob, "batched-state-dict", 10, 7).values
    assert wide["stochastic_unclipped_mean"] == pytest.approx(zero_mean_gaussian_mean_norm(4, 4.0), rel=0.04)
    assert wide["stochastic_clipped_rms"] < 0.8 * wide["stochastic_unclipped_rms"]
    assert wide["stochastic_clipped_rms"] <= 2 * math.pi


def test_bad_action_norm_requests_are_one_line_errors(cli, tmp_db_path):
    db = str(tmp_db_path)
    _trained(cli, db, "ppo", "batched")

    def refused(*argv, message: str) -> None:
        code, out, err = cli("evaluate", *argv, "--db", db)
        assert code == 2 and out == "", (code, out, err)
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and message in err, err

    refused("--action-norms", message="exactly one of --job ID and --env ENV")
    refused("--action-norms", "--job", "1", "--env", "planar-reach", message="exactly one of")
    refused("--action-norms", "--job", "1", "--mode", "deterministic", message="measures both modes")
    refused("--env", "planar-reach", message="only with --action-norms")
    refused(message="give --job ID")
    refused("--action-norms", "--env", "nowhere", message="unknown env")
    refused("--action-norms", "--env", "tiago-reach", message="no finished training run of tiago-reach")
    refused("--action-norms", "--job", "9", message="no job 9")
    refused("--action-norms", "--env", "planar-reach", "--shard", "2/2", message="--shard must be K/N")
    refused("--action-norms", "--env", "planar-reach", "--shard", "x", message="--shard must be K/N")
    refused("--action-norms", "--job", "1", "--shard", "0/2", message="--shard applies to --action-norms --env")
    refused("--job", "1", "--shard", "0/2", message="--shard applies to --action-norms --env")
    assert Database(db).jobs(kind="action_norms") == []


def test_the_report_counts_agreeing_cells_per_candidate_with_the_learning_tables_verdicts(cli, tmp_db_path):
    from taskexp.reporting.learning_tables import learning_report
    from taskexp.reporting.runs import load_selection
    from taskexp.reporting.verdicts import counts

    db = str(tmp_db_path)
    code, _, err = cli("sweep", *RUN, "--method", "taas", "--nsr", "0", "--seeds", "5", "--trainer", "batched",
                       "--db", db)
    assert code == 0, err
    for shard, count in (("0/2", 3), ("1/2", 2)):  # two processes share the runs
        code, out, err = cli("evaluate", "--action-norms", "--env", "planar-reach", "--shard", shard, "--db", db)
        assert code == 0 and f"{count} action_norms evaluations (0 reused)" in err, err
        # stderr is no terminal here: plain lines (each run of at most ten), nothing on stdout
        lines = err.strip().splitlines()
        assert [line.split("]")[0] for line in lines[:-1]] == [f"[{k}/{count}" for k in range(1, count + 1)], err
        assert all("stochastic_clipped_rms=" in line and "(reused)" not in line for line in lines[:-1]), err
        assert lines[-1].startswith(f"{count} action_norms evaluations (0 reused) in ") and out == "", (out, err)
    code, out, err = cli("evaluate", "--action-norms", "--env", "planar-reach", "--db", db)
    assert code == 0 and "5 action_norms evaluations (5 reused)" in err and out == "", (out, err)
    assert sum(line.endswith("(reused)") for line in err.splitlines()) == 5, err
    code, out, err = cli("report", "--table", "action-norms", "--env", "planar-reach", "--db", db, "--format", "json")
    assert code == 0, err
    records = {record["candidate"]: record for record in json.loads(out)}
    assert set(records) == {*CANDIDATES, "curve_last_rms", "curve_mean_rms"}
    for record in records.values():
        assert record["thesis_cells"] == 35 and record["judged"] == 1
        assert sum(record[v] for v in ("agree", "differ", "undecided")) == 1
        (cell,) = record["cells"]
        assert (cell["std"], cell["nsr"], cell["n"]) == (0.7, 0.0, 5) and cell["thesis"] == 0.83
    # the stored definition is judged as the learning table judges its rms_action_norm (same verdict)
    table = learning_report(load_selection(Database(db), "planar-reach"), "action-norm", "planar-reach",
                            compare=True)
    (ours,) = [r for r in table.records if r["thesis"] is not None]
    assert records[STORED_CANDIDATE]["cells"][0]["verdict"] == ours["verdict"]
    assert records[STORED_CANDIDATE]["cells"][0]["mean"] == pytest.approx(ours["ours"]["mean"], rel=1e-9)
    assert counts([]) == {"agree": 0, "differ": 0, "undecided": 0, "not judged": 0}
    # the deterministic policy of a barely trained agent hardly moves: far below the thesis' 0.83
    assert records["deterministic_clipped_rms"]["differ"] == 1
    code, out, err = cli("report", "--table", "action-norms", "--env", "tiago-reach", "--db", db)
    assert code == 2 and "no finished training runs for tiago-reach" in err


def _progress_output(capsys, monkeypatch, total: int, terminal: bool) -> tuple[str, str]:
    from taskexp.cli.evaluate import _progress

    monkeypatch.delenv("FORCE_COLOR", raising=False)
    monkeypatch.setenv("TTY_COMPATIBLE", "1" if terminal else "0")
    capsys.readouterr()
    with _progress(total) as report:
        for done in range(1, total + 1):
            report(done, done // 2, f"[{done}/{total}] job {100 + done}")
    captured = capsys.readouterr()
    return captured.out, captured.err


def test_action_norm_progress_is_sparse_lines_in_a_log_and_a_bar_on_a_terminal(capsys, monkeypatch):
    out, err = _progress_output(capsys, monkeypatch, 25, terminal=False)
    # the first run, then one line per 10 % completed (25 runs: every 2.5 runs), the last one included
    assert err.splitlines() == [f"[{k}/25] job {100 + k}" for k in (1, 3, 5, 8, 10, 13, 15, 18, 20, 23, 25)]
    assert out == ""
    out, err = _progress_output(capsys, monkeypatch, 4, terminal=False)
    assert err.splitlines() == [f"[{k}/4] job {100 + k}" for k in range(1, 5)] and out == ""
    assert _progress_output(capsys, monkeypatch, 0, terminal=False) == ("", "")
    out, err = _progress_output(capsys, monkeypatch, 25, terminal=True)
    assert "action norms" in err and "25/25" in err and "reused 12" in err and "[1/25]" not in err and out == ""
