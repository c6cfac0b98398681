"""Reruns: a stored training job trained again from its configuration, its numbers set beside the stored ones.

``taskexp rerun --job ID`` (:mod:`taskexp.cli.rerun`) checks the job (:func:`rerun_request`: it exists, is a
finished training run whose configuration this taskexp rebuilds), trains it again in this process into a
scratch database (:func:`rerun`; never the source, which is only read) and compares (:func:`compare`): each
final evaluation's performance, success, action norm and mean return, the two learning curves and the final
policy's parameters (SHA-256, where the stored policy is in the artifact store), identical or how far apart;
and the provenance of both machines where it differs
(:func:`provenance_differences`: package versions, git commit, the machine of
:func:`~taskexp.storage.provenance.machine_provenance`).

Where bit-exactness holds (docs/runs-and-sweeps.md § "Reruns"): on the same machine with the same versions a
Stable-Baselines3 run reproduces bit for bit, and so does a batched run trained by the batch-invariant
batched trainer (its summary's ``batch_invariant``; docs/batched.md § Batch invariance), although the rerun
trains it *alone*: its numbers do not depend on the group it trained in. A batched run stored before (no
``batch_invariant``) depended on its group and on that code's rounding, so its rerun is not expected to be
identical, even where it trained alone: :attr:`RerunRequest.expect_identical`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from taskexp.errors import TaskexpError
from taskexp.jobs.evaluate import finished_training_job
from taskexp.storage import Database, Job
from taskexp.storage.artifacts import BLOB, POLICY
from taskexp.storage.provenance import PROVENANCE, config_key, git_commit, package_versions
from taskexp.trainers import ProgressFn, ResultRows

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.agents.config import RunConfig

#: The final-evaluation numbers compared, per mode.
METRICS = ("performance", "success", "rms_action_norm", "mean_return")
MODES = ("stochastic", "deterministic")


@dataclass(frozen=True)
class RerunRequest:
    """A checked request: the stored job, its run and its result rows by kind."""

    job: Job
    run: RunConfig
    rows: dict[str, list[dict]]
    policy: bytes | None = None  # the stored final policy's bytes, where the artifact store has them

    @property
    def summary(self) -> dict:
        """The stored job's (last) ``summary`` row, ``{}`` where it has none."""
        return (self.rows.get("summary") or [{}])[-1]

    @property
    def group_size(self) -> int:
        """How many runs the stored job trained with (batched groups; 1 for SB3 runs)."""
        return int(self.summary.get("group_size") or 1)

    @property
    def batched_before_invariance(self) -> bool:
        """A batched job trained before the batched trainer was batch-invariant (its summary lacks
        ``batch_invariant``): its numbers depended on its group and on that code's rounding."""
        return self.run.trainer == "batched" and not self.summary.get("batch_invariant", False)

    @property
    def expect_identical(self) -> bool:
        """Whether a rerun on the same machine and versions should reproduce the job bit for bit (SB3 runs and
        batch-invariant batched runs, whatever their group: the rerun trains a batched job alone)."""
        return not self.batched_before_invariance


def rerun_request(db: Database, job_id: int) -> RerunRequest:
    """Check everything a rerun of job ``job_id`` needs (one-line :class:`TaskexpError` otherwise)."""
    from taskexp.agents.config import RunConfig

    job = finished_training_job(db, job_id, "stored numbers to compare with")
    rows: dict[str, list[dict]] = {}
    for result in job.results:
        rows.setdefault(result.kind, []).append(result.data)
    if {row.get("mode") for row in rows.get("eval", [])} < set(MODES):
        raise TaskexpError(f"job {job_id} has no stored final evaluations of both modes")
    try:
        run = RunConfig.from_config(job.config)
    except (TaskexpError, TypeError) as exc:
        raise TaskexpError(f"job {job_id}'s configuration cannot be rebuilt by this taskexp: {exc}") from None
    return RerunRequest(job, run, rows, _stored_policy(db, rows))


def _stored_policy(db: Database, rows: dict[str, list[dict]]) -> bytes | None:
    """The stored policy's bytes (checksum verified), or ``None`` (none stored, no store, missing, corrupt)."""
    policies = rows.get(POLICY) or []
    store = db.artifacts
    if not policies or store is None:
        return None
    policy = policies[-1]
    try:
        return store.get(policy["sha256"], policy.get("bytes"))
    except (TaskexpError, OSError, KeyError):
        return None


def parameters_digest(blob: bytes, form: str) -> str:
    """SHA-256 of a policy's parameters: of an ``sb3-zip``'s ``policy.pth`` (the zip's other members hold
    timestamps and the save time), of a ``batched-state-dict`` the whole artifact."""
    import hashlib
    import io
    import zipfile

    if form == "sb3-zip":
        with zipfile.ZipFile(io.BytesIO(blob)) as archive:
            blob = archive.read("policy.pth")
    return hashlib.sha256(blob).hexdigest()


def rerun(request: RerunRequest, into: Database, progress: ProgressFn | None = None) -> tuple[ResultRows, Job]:
    """Train ``request``'s run again in this process and store it in ``into`` (always a new attempt; no policy
    stored, its digest compared): the new rows (the policy's and the ``provenance`` row included) and job."""
    from taskexp.jobs.cached import run_cached
    from taskexp.jobs.executor import run_job

    config = request.run.to_config()
    rows, _ = run_cached(into, config, lambda: run_job(config, progress), seed=request.run.seed, force=True,
                         artifacts=False)
    key = config_key(config)
    job = max((job for job in into.jobs(kind="train") if job.key == key), key=lambda job: job.id)
    return rows, job


@dataclass
class Difference:
    """One compared number: stored, new and how far apart (``None`` where not numeric)."""

    name: str
    stored: Any
    new: Any

    @property
    def identical(self) -> bool:
        return self.stored == self.new

    @property
    def absolute(self) -> float | None:
        if isinstance(self.stored, bool) or not isinstance(self.stored, (int, float)) or not isinstance(
                self.new, (int, float)):
            return None
        return abs(float(self.new) - float(self.stored))

    @property
    def relative(self) -> float | None:
        absolute = self.absolute
        if absolute is None or self.stored == 0:
            return None
        return absolute / abs(float(self.stored))

    def verdict(self) -> str:
        if self.identical:
            return "identical"
        if self.absolute is None:
            return "differs"
        relative = "" if self.relative is None else f", {self.relative:.2%}"
        return f"Δ {self.absolute:.4g}{relative}"

    def to_dict(self) -> dict:
        return {"name": self.name, "stored": self.stored, "new": self.new, "identical": self.identical,
                "absolute": self.absolute, "relative": self.relative}


@dataclass
class Comparison:
    """Stored against new: the final evaluations (``evaluations[mode]``), the curves and the policy digest."""

    evaluations: dict[str, list[Difference]] = field(default_factory=dict)
    others: list[Difference] = field(default_factory=list)  # curves (largest |Δ|), policy digest

    @property
    def identical(self) -> bool:
        return all(d.identical for d in [*self.others, *(d for ds in self.evaluations.values() for d in ds)])

    def to_dict(self) -> dict:
        return {"identical": self.identical,
                "evaluations": {mode: [d.to_dict() for d in ds] for mode, ds in self.evaluations.items()},
                "others": [d.to_dict() for d in self.others]}


def _by_kind(rows: ResultRows) -> dict[str, list[dict]]:
    found: dict[str, list[dict]] = {}
    for kind, data in rows:
        found.setdefault(kind, []).append(data)
    return found


def _curve_difference(name: str, stored: dict | None, new: dict | None) -> Difference | None:
    """``name``'s curve: identical (0, 0), or its largest |Δ| over the arrays both have (``None`` if either
    lacks it)."""
    if not stored or not new:
        return None
    if stored == {key: new.get(key) for key in stored}:
        return Difference(f"{name} (largest |Δ|)", 0.0, 0.0)
    largest = 0.0
    for key, values in stored.items():
        other = new.get(key)
        if isinstance(values, list) and isinstance(other, list) and len(values) == len(other):
            with_numbers = [(a, b) for a, b in zip(values, other, strict=True)
                            if isinstance(a, (int, float)) and isinstance(b, (int, float))]
            largest = max([largest, *(abs(float(b) - float(a)) for a, b in with_numbers if math.isfinite(a - b))])
    return Difference(f"{name} (largest |Δ|)", 0.0, largest or math.nan)  # nan: differs, not in numbers


def compare(stored: dict[str, list[dict]], new_rows: ResultRows, stored_policy: bytes | None = None) -> Comparison:
    """The stored rows (by kind) against a rerun's rows; with the stored policy's bytes, also the final
    policies' parameters (:func:`parameters_digest`)."""
    new = _by_kind(new_rows)
    comparison = Comparison()
    for mode in MODES:
        old = next(row for row in stored["eval"] if row["mode"] == mode)
        again = next(row for row in new["eval"] if row["mode"] == mode)
        comparison.evaluations[mode] = [Difference(metric, old.get(metric), again.get(metric)) for metric in METRICS]
    for kind in ("train_curve", "curve"):
        difference = _curve_difference(kind, (stored.get(kind) or [{}])[-1], (new.get(kind) or [{}])[-1])
        if difference is not None:
            comparison.others.append(difference)
    old_policy, new_policy = (stored.get(POLICY) or [{}])[-1], (new.get(POLICY) or [{}])[-1]
    if stored_policy is not None and new_policy.get(BLOB) is not None and old_policy.get("format") == new_policy.get(
            "format"):
        form = str(new_policy["format"])
        comparison.others.append(Difference("policy (parameters sha256)", parameters_digest(stored_policy, form),
                                            parameters_digest(new_policy[BLOB], form)))
    return comparison


def provenance_of(job: Job) -> dict[str, Any]:
    """A job's recorded provenance, flat: package versions, ``git commit``, ``machine.<field>``."""
    versions = dict(job.versions or {})
    machine = versions.pop("machine", None)
    flat: dict[str, Any] = {**versions, "git commit": job.git_commit}
    if isinstance(machine, dict):
        flat.update({f"machine.{name}": value for name, value in machine.items()})
    return flat


def provenance_here(rows: ResultRows) -> dict[str, Any]:
    """This process' provenance as a rerun records it (the ``provenance`` row of its rows)."""
    machine = next((data for kind, data in rows if kind == PROVENANCE), {})
    return {**package_versions(), "git commit": git_commit(),
            **{f"machine.{name}": value for name, value in machine.items()}}


def provenance_differences(stored: dict[str, Any], new: dict[str, Any]) -> list[Difference]:
    """The provenance fields that differ (a field one side did not record counts as ``None`` there)."""
    names = list(dict.fromkeys([*stored, *new]))
    return [Difference(name, stored.get(name), new.get(name)) for name in names if stored.get(name) != new.get(name)]
