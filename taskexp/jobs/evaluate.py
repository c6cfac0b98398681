"""``evaluate`` jobs: a stored policy evaluated again, without training, stored as a job of its own.

The job's configuration names what is evaluated and how: ``{"kind": "evaluate", "env", "method",
"job": <the training job's key>, "policy": <the policy's SHA-256>, "episodes", "mode", "seed"}``
(the policy's digest tells the attempts of one key apart: each ``--force`` trains another policy).
Its rows: one ``eval`` row (:class:`~taskexp.agents.evaluation.Evaluation`) and a ``summary``
(``job``: the training job's id, ``format``, ``wall_s``). With the run's settings (its
``eval_episodes``, seed ``seed + EVAL_SEED_OFFSET``: the defaults) it reproduces the run's stored
``eval`` row of that mode exactly (:func:`taskexp.trainers.policies.evaluate_stored`).

Everything is checked before a job is recorded: an unknown job, one that is not a finished training
run, one without a stored policy (trained before policies were stored, or with ``--no-save-policy``),
a missing or corrupt artifact (checksum mismatch) are one-line errors and store nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from taskexp.errors import ConfigError, TaskexpError
from taskexp.storage import Database, Job
from taskexp.storage.artifacts import POLICY, ENV_VAR
from taskexp.trainers import EVAL_SEED_OFFSET, ResultRows
from taskexp.validation import whole

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.agents.config import RunConfig

MODES = ("stochastic", "deterministic")
#: Largest evaluation seed (shelf copies add their index to it; the trainers' is at most 2**31 − 1 + 1,000,003).
MAX_EVAL_SEED = 2**32 - 2**16


@dataclass(frozen=True)
class EvaluationRequest:
    """A checked request: the training job, its run, its policy (row and verified bytes) and the settings."""

    job: Job
    run: RunConfig
    policy: dict
    blob: bytes
    episodes: int
    mode: str
    seed: int

    @property
    def config(self) -> dict:
        """The ``evaluate`` job's configuration (its key)."""
        return {"kind": "evaluate", "env": self.job.env, "method": self.job.method, "job": self.job.key,
                "policy": self.policy["sha256"], "episodes": self.episodes, "mode": self.mode, "seed": self.seed}

    def compute(self) -> ResultRows:
        from taskexp.trainers.policies import evaluate_stored

        started = time.perf_counter()
        result = evaluate_stored(self.run, self.blob, self.policy["format"], self.episodes,
                                 self.mode == "deterministic", self.seed)
        return [("eval", result.to_dict()), ("summary", {"job": self.job.id, "format": self.policy["format"],
                                                          "wall_s": time.perf_counter() - started})]


def finished_training_job(db: Database, job_id: int, lacking: str) -> Job:
    """Job ``job_id`` of ``db`` if it is a finished training run, else a one-line :class:`TaskexpError`
    (``lacking``: what an unfinished job does not have, for the message)."""
    job = db.job(job_id)
    if job is None:
        raise TaskexpError(f"no job {job_id} in {db.url}")
    if job.kind != "train":
        raise TaskexpError(f"job {job_id} is not a training run (it is a job of kind {job.kind})")
    if job.status != "done":
        raise TaskexpError(f"job {job_id} is {job.status}, not done: it has no {lacking}")
    return job


def stored_policy(db: Database, job_id: int) -> tuple[Job, dict, bytes]:
    """A finished training job, its ``policy`` row and the policy's bytes (checksum verified)."""
    job = finished_training_job(db, job_id, "final policy")
    rows = [result.data for result in job.results if result.kind == POLICY]
    if not rows:
        raise TaskexpError(f"job {job_id} has no stored policy (it was trained before policies were stored, or with "
                           "--no-save-policy); train it again with --force to get one")
    policy = rows[-1]
    store = db.artifacts
    if store is None:
        raise TaskexpError(f"database {db.url} has no artifact store; set ${ENV_VAR} to the folder of its policies")
    try:
        blob = store.get(policy["sha256"], policy.get("bytes"))
    except TaskexpError as exc:
        raise TaskexpError(f"the policy of job {job_id}: {exc}") from None
    return job, policy, blob


def evaluation_request(db: Database, job_id: int, episodes: int | None = None, mode: str = "stochastic",
                       seed: int | None = None) -> EvaluationRequest:
    """Check everything an evaluation of job ``job_id`` needs; defaults are the run's final evaluation's."""
    from taskexp.agents.config import RunConfig

    if mode not in MODES:
        raise ConfigError("mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    if episodes is not None:
        episodes = whole("episodes", episodes, 1, 10**6)
    if seed is not None:
        seed = whole("seed", seed, 0, MAX_EVAL_SEED)
    job, policy, blob = stored_policy(db, job_id)
    try:
        run = RunConfig.from_config(job.config)
    except (TaskexpError, TypeError) as exc:
        raise TaskexpError(f"job {job_id}'s configuration cannot be rebuilt by this taskexp: {exc}") from None
    return EvaluationRequest(job, run, policy, blob, run.eval_episodes if episodes is None else episodes, mode,
                             run.seed + EVAL_SEED_OFFSET if seed is None else seed)


def run_evaluation(db: Database, request: EvaluationRequest, force: bool = False) -> tuple[ResultRows, bool]:
    """Run (or reuse) the ``evaluate`` job of ``request``: ``(rows, reused)``."""
    from taskexp.jobs.cached import run_cached

    return run_cached(db, request.config, request.compute, seed=request.job.seed, force=force)


# ---- every candidate action norm of a stored policy (docs/action_norm.md) ----------------------------------


@dataclass(frozen=True)
class ActionNormsRequest:
    """A checked ``action_norms`` request: the training job, its run, its policy and the evaluation settings.

    Its job's configuration, ``{"kind": "action_norms", "env", "method", "job": <the training job's key>,
    "policy": <the policy's SHA-256>, "episodes", "seed"}``, is a kind of its own (the ``evaluate`` jobs
    keep theirs); its rows: one ``action_norms`` row (:meth:`taskexp.agents.action_norms.ActionNorms.row`: every
    candidate, both evaluations' metrics, the learned stds) and a ``summary`` (``job``, ``format``, ``wall_s``).
    """

    job: Job
    run: RunConfig
    policy: dict
    blob: bytes
    episodes: int
    seed: int

    @property
    def config(self) -> dict:
        """The ``action_norms`` job's configuration (its key)."""
        return {"kind": "action_norms", "env": self.job.env, "method": self.job.method, "job": self.job.key,
                "policy": self.policy["sha256"], "episodes": self.episodes, "seed": self.seed}

    def compute(self) -> ResultRows:
        from taskexp.jobs.action_norms import measure_stored

        started = time.perf_counter()
        result = measure_stored(self.run, self.blob, self.policy["format"], self.episodes, self.seed)
        return [("action_norms", result.row()), ("summary", {"job": self.job.id, "format": self.policy["format"],
                                                              "wall_s": time.perf_counter() - started})]


def action_norms_request(db: Database, job_id: int, episodes: int | None = None,
                         seed: int | None = None) -> ActionNormsRequest:
    """Check everything the action-norm evaluation of job ``job_id`` needs; defaults are the run's final
    evaluation's (its ``eval_episodes``, seed ``seed + EVAL_SEED_OFFSET``)."""
    request = evaluation_request(db, job_id, episodes, "stochastic", seed)
    return ActionNormsRequest(request.job, request.run, request.policy, request.blob, request.episodes, request.seed)


def run_action_norms(db: Database, request: ActionNormsRequest, force: bool = False) -> tuple[ResultRows, bool]:
    """Run (or reuse) the ``action_norms`` job of ``request``: ``(rows, reused)``."""
    from taskexp.jobs.cached import run_cached

    return run_cached(db, request.config, request.compute, seed=request.job.seed, force=force)


def jobs_with_policies(db: Database, env: str) -> tuple[list[int], int]:
    """Ids of the finished training jobs of ``env`` (an arm's env id, ``reach[panda]``, as the reports name it)
    that have a stored policy, oldest first, and how many finished ones of ``env`` have none."""
    with_policy, without = [], 0
    for job in db.jobs(kind="train", status="done"):
        if _run_env(job.config) != env:
            continue
        full = db.job(job.id)
        if full is not None and any(result.kind == POLICY for result in full.results):
            with_policy.append(job.id)
        else:
            without += 1
    return with_policy, without


def _run_env(config: dict) -> str | None:
    """The env id of a stored run (``reach[panda]`` for an arm), as :func:`taskexp.reporting.runs.run_env`
    names it (the reporting layer sits above this one)."""
    env, robot, ee_link = config.get("env"), config.get("robot"), config.get("ee_link")
    if robot is None:
        return env
    return f"{env}[{robot}{'' if ee_link is None else '|' + ee_link}]"
