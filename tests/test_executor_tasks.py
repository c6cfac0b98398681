"""Executors run *tasks* of one or more jobs; one outcome per job."""

from __future__ import annotations

import sys

import pytest

from taskexp.jobs.executor import InlineExecutor, JobOutcome, ProcessPoolJobExecutor, run_task


def call(x: int, target: str = "succeed", **extra) -> dict:
    return {"kind": "call", "target": f"jobs_helpers:{target}", "group_target": "jobs_helpers:succeed_group", "x": x,
            "steps": 5, **extra}


def drain(executor, expected: int) -> dict[int, JobOutcome]:
    outcomes: dict[int, JobOutcome] = {}
    for _ in range(200):
        outcomes.update((o.job_id, o) for o in executor.wait(0.1))
        if len(outcomes) == expected:
            return outcomes
    raise AssertionError(f"only {len(outcomes)} of {expected} outcomes")


def test_a_task_of_one_runs_the_job_and_reports_its_progress():
    reports = []
    [outcome] = run_task([(7, call(1))], lambda job_id, steps: reports.append((job_id, steps)))
    assert (outcome.job_id, outcome.rows, outcome.error) == (7, [("value", {"x": 1})], None)
    assert reports == [(7, 5)]


def test_a_task_of_several_call_jobs_runs_their_group_function():
    reports = []
    outcomes = run_task([(1, call(10)), (2, call(20)), (3, call(30))], lambda j, s: reports.append((j, s)))
    assert [(o.job_id, o.rows) for o in outcomes] == [(j, [("value", {"x": x, "group": 3})])
                                                     for j, x in ((1, 10), (2, 20), (3, 30))]
    assert sorted(reports) == [(1, 15), (2, 15), (3, 15)]  # one shared count, reported for every member


def test_a_group_of_train_jobs_without_the_batched_trainer_fails_every_member_clearly(monkeypatch):
    monkeypatch.setitem(sys.modules, "taskexp.trainers.batched", None)  # as if the module did not exist
    outcomes = run_task([(1, {"kind": "train"}), (2, {"kind": "train"})])
    assert [o.job_id for o in outcomes] == [1, 2]
    for outcome in outcomes:
        assert outcome.rows is None and "needs the batched trainer" in outcome.error
        assert "taskexp.trainers.batched.train_group" in outcome.error


def test_mixed_or_ungroupable_tasks_fail_their_members():
    outcomes = run_task([(1, {"kind": "call", "target": "jobs_helpers:succeed", "x": 1}), (2, {"kind": "train"})])
    assert all("cannot run as one task" in o.error for o in outcomes)
    outcomes = run_task([(1, call(1, target="fail")), (2, call(2, target="fail", group_target="jobs_helpers:fail"))])
    assert all(o.error is not None for o in outcomes)


def test_inline_executor_takes_tasks():
    executor = InlineExecutor()
    executor.submit([(1, call(1))])
    executor.submit([(2, call(2)), (3, call(3))])
    assert executor.progress() == {1: 5, 2: 10, 3: 10}
    assert sorted(o.job_id for o in executor.wait(0)) == [1, 2, 3]


@pytest.mark.parametrize("workers", [1])
def test_process_pool_runs_a_task_of_several_jobs_and_counts_tasks(workers):
    executor = ProcessPoolJobExecutor(workers)
    try:
        assert executor.capacity == workers  # capacity counts tasks, not jobs
        executor.submit([(1, call(1)), (2, call(2))])
        outcomes = drain(executor, 2)
        assert {j: o.rows for j, o in outcomes.items()} == {1: [("value", {"x": 1, "group": 2})],
                                                             2: [("value", {"x": 2, "group": 2})]}
        crash = "jobs_helpers:crash_group"
        executor.submit([(3, call(3, group_target=crash)), (4, call(4, group_target=crash))])
        outcomes = drain(executor, 2)
        assert all("worker process died" in o.error for o in outcomes.values())  # both members of the lost task
    finally:
        executor.shutdown()
