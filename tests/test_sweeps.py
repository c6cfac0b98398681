"""Sweep expansion, planning, resume after a crash, failure recording, executors."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import pytest

from taskexp.jobs.executor import InlineExecutor, ProcessPoolJobExecutor
from taskexp.jobs.grid import expand_grid
from taskexp.jobs.sweep import plan_sweep, run_sweep
from taskexp.errors import TaskexpError
from taskexp.storage import Database
from taskexp.storage.provenance import config_key


def call_jobs(target: str, values) -> list[dict]:
    return [{"kind": "call", "target": f"jobs_helpers:{target}", "x": x, "steps": 10} for x in values]


def statuses(db: Database) -> dict[int, str]:
    return {job.config["x"]: job.status for job in db.jobs(kind="call")}


def test_expand_grid_is_the_full_product_with_stable_keys():
    configs = expand_grid("planar-reach", "taas", [1.0, 0.3], range(4), 1000, {"nsr": [0, 50, 90]})
    assert len(configs) == 2 * 3 * 4
    assert len({config_key(c.to_config()) for c in configs}) == 24
    again = expand_grid("planar-reach", "taas", [1.0, 0.3], range(4), 1000, {"nsr": [0, 50, 90]})
    assert [config_key(c.to_config()) for c in configs] == [config_key(c.to_config()) for c in again]
    assert {(c.std, c.nsr, c.seed) for c in configs} == {(s, n, k) for s in (1.0, 0.3) for n in (0, 50, 90)
                                                         for k in range(4)}


def test_expand_grid_applies_options_only_to_the_methods_that_use_them():
    configs = expand_grid("planar-reach", "ppo,taas", [1.0], range(3), 1000, {"nsr": [0, 50, 90]})
    ppo = [c for c in configs if c.method == "ppo"]
    assert len(ppo) == 3 and all(c.nsr is None and c.power is None for c in ppo)
    assert sorted({c.nsr for c in configs if c.method == "taas"}) == [0, 50, 90]
    assert len(configs) == 3 + 9
    assert len(expand_grid("planar-reach", ["taas", "taas"], [1.0, 1.0], [0, 0], 1000)) == 1  # no repeats


def test_expand_grid_refuses_options_no_chosen_method_uses_and_oversized_grids():
    with pytest.raises(TaskexpError, match="nsr does not apply to method ppo"):
        expand_grid("planar-reach", "ppo", [1.0], range(3), 1000, {"nsr": [0, 50]})
    with pytest.raises(TaskexpError, match="6 runs, more than 5"):
        expand_grid("planar-reach", "taas", [1.0, 0.5], range(3), 1000, max_runs=5)


def test_plan_records_pending_jobs_once(tmp_db):
    db = Database(tmp_db)
    configs = call_jobs("succeed", range(3))
    assert plan_sweep(db, configs, record=False).todo[0][0] == -1
    assert db.jobs() == []  # a dry run records nothing
    first = plan_sweep(db, configs)
    assert len(first.todo) == 3 and first.done == 0
    second = plan_sweep(db, configs)
    assert [job_id for job_id, _ in second.todo] == [job_id for job_id, _ in first.todo]
    assert len(db.jobs()) == 3


def test_run_sweep_stores_results_and_skips_them_next_time(tmp_db):
    db = Database(tmp_db)
    configs = call_jobs("succeed", range(3))
    status = run_sweep(db, plan_sweep(db, configs), InlineExecutor())
    assert (status.done, status.failed) == (3, 0)
    assert set(statuses(db).values()) == {"done"}
    assert [r.data for r in db.find_done(config_key(configs[1])).results] == [{"x": 1}]
    again = plan_sweep(db, configs)
    assert (again.done, len(again.todo)) == (3, 0)


def test_failing_job_is_recorded_and_does_not_stop_the_sweep(tmp_db):
    db = Database(tmp_db)
    configs = call_jobs("succeed", [0]) + call_jobs("fail", [1]) + call_jobs("succeed", [2])
    status = run_sweep(db, plan_sweep(db, configs), InlineExecutor())
    assert (status.done, status.failed) == (2, 1)
    assert statuses(db) == {0: "done", 1: "failed", 2: "done"}
    failed = db.jobs(status="failed")[0]
    assert "RuntimeError: job 1 failed on purpose" in failed.error
    retry = plan_sweep(db, configs)
    assert [config["x"] for _, config in retry.todo] == [1]
    assert retry.todo[0][0] == failed.id  # the failed job's row is reused, not duplicated


def test_resume_after_a_simulated_coordinator_crash(tmp_db):
    db = Database(tmp_db)
    configs = call_jobs("succeed", range(4))
    plan = plan_sweep(db, configs)
    # The coordinator died after job 0 finished and while job 1 was running.
    db.mark_running(plan.todo[0][0])
    db.finish_job(plan.todo[0][0], [("value", {"x": 0})])
    db.mark_running(plan.todo[1][0])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    with sqlite3.connect(db.path) as connection:  # its owner: a process that is gone
        connection.execute("UPDATE jobs SET owner_pid = ?, owner_started = NULL WHERE id = ?",
                           (dead.pid, plan.todo[1][0]))
    connection.close()
    assert db.is_stale(db.job_states([plan.todo[1][0]])[plan.todo[1][0]])
    resumed = plan_sweep(db, configs)
    assert resumed.done == 1
    assert [config["x"] for _, config in resumed.todo] == [1, 2, 3]
    status = run_sweep(db, resumed, InlineExecutor())
    assert set(statuses(db).values()) == {"done"} and (status.done, status.elsewhere) == (4, 0)
    assert len(db.jobs()) == 4  # the orphaned job's row was reclaimed, not duplicated


def test_ctrl_c_keeps_finished_jobs_and_requeues_the_interrupted_one(tmp_db):
    db = Database(tmp_db)
    configs = call_jobs("succeed", [0]) + call_jobs("interrupt", [1]) + call_jobs("succeed", [2])
    with pytest.raises(KeyboardInterrupt):
        run_sweep(db, plan_sweep(db, configs), InlineExecutor())
    assert statuses(db) == {0: "done", 1: "pending", 2: "pending"}
    assert db.jobs(status="pending")[0].error == "interrupted"


def test_process_pool_runs_jobs_and_survives_a_killed_worker(tmp_db):
    db = Database(tmp_db)
    configs = (call_jobs("succeed", [0]) + call_jobs("crash", [1]) + call_jobs("succeed", [2, 3])
               + call_jobs("fail", [4]))
    status = run_sweep(db, plan_sweep(db, configs), ProcessPoolJobExecutor(workers=1), poll_seconds=0.1)
    assert statuses(db) == {0: "done", 1: "failed", 2: "done", 3: "done", 4: "failed"}
    assert (status.done, status.failed) == (3, 2)
    errors = {job.config["x"]: job.error for job in db.jobs(status="failed")}
    assert "worker process died" in errors[1]
    assert "failed on purpose" in errors[4]


def test_a_killed_worker_fails_only_its_own_job(tmp_db):
    db = Database(tmp_db)
    configs = call_jobs("crash", [0]) + call_jobs("succeed", [1, 2])
    configs[0]["sleep"], configs[1]["sleep"] = 0.5, 2.0  # job 1 is still running when job 0's worker dies
    status = run_sweep(db, plan_sweep(db, configs), ProcessPoolJobExecutor(workers=2), poll_seconds=0.1)
    assert statuses(db) == {0: "failed", 1: "done", 2: "done"}
    assert status.failed == 1


def test_sweep_runs_batched_jobs_as_groups_and_other_jobs_alone(tmp_db):
    from taskexp.jobs.grid import expand_grid
    from taskexp.jobs.sweep import plan_tasks

    configs = [c.to_config() for c in expand_grid("planar-reach", "taas,ppo", [1.0], range(2), 3000, {"nsr": [50]})]
    configs += [c.to_config() for c in expand_grid("planar-reach", "ppo", [1.0], range(1), 3000, trainer="sb3")]
    db = Database(tmp_db)
    plan = plan_sweep(db, configs)
    tasks = plan_tasks(plan.todo, workers=1)
    assert sorted(len(task) for task in tasks) == [1, 2, 2]  # taas seeds 0-1, ppo seeds 0-1, the sb3 run alone
    status = run_sweep(db, plan, InlineExecutor())
    assert (status.done, status.failed) == (5, 0)
    sizes = {}
    for job in db.jobs(kind="train"):
        summary = next(r.data for r in db.find_done(job.key).results if r.kind == "summary")
        sizes[(job.config["method"], job.config["trainer"], job.config["seed"])] = summary.get("group_size")
    assert sizes == {("taas", "batched", 0): 2, ("taas", "batched", 1): 2, ("ppo", "batched", 0): 2,
                     ("ppo", "batched", 1): 2, ("ppo", "sb3", 0): None}
