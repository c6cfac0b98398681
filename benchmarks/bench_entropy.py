"""Benchmark: batched local-entropy measurement against a per-configuration Python loop.

Run by hand:  .venv/bin/python benchmarks/bench_entropy.py

It times, in one process,

1. ``taskexp.exploration.measure.measure`` (all configurations and samples as arrays) on the
   default local measurement: planar arm, 100 configurations × 100 samples, E‖u‖² = 0.5,
   the joint-space baseline plus Jacobian methods of power -1..2 in steps of 0.5;
2. a straightforward loop written here: for each configuration its own ``np.linalg.svd``,
   its own noise draw, its own step, fit and entropy. It consumes exactly the same random
   numbers in the same order (configurations from ``default_rng(seed)``, noise from
   ``default_rng([seed, 1])``, one configuration's block after the other — NumPy's
   generators give the same stream in chunks as in one draw), so both must agree to
   rounding error, which the script checks;

and then the wall time of ``taskexp entropy --power -1..2`` as a fresh subprocess in an
empty temporary directory (interpreter start-up, imports, measuring and storing included;
target < 3 s).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from scipy import stats

from taskexp.exploration.measure import EntropySpec, measure
from taskexp.robots import load

T = TypeVar("T")

ENV, NORM, CONFIGS, SAMPLES, SEED = "planar-reach", 0.5, 100, 100, 0
POWERS = [-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0]
SINGULAR_FLOOR = 1e-6
REPEATS = 5


def specs() -> list[EntropySpec]:
    rows = [EntropySpec(ENV, "joint", None, None, "local", NORM, CONFIGS, SAMPLES, SEED)]
    return rows + [EntropySpec(ENV, "jacobian", p, None, "local", NORM, CONFIGS, SAMPLES, SEED) for p in POWERS]


# --- the straightforward reference implementation --------------------------------------------


def planar_fk(q: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    phi = np.cumsum(q, axis=-1)
    return np.stack([(lengths * np.cos(phi)).sum(-1), (lengths * np.sin(phi)).sum(-1)], -1)


def planar_jacobian(q: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    phi = np.cumsum(q)
    jac = np.zeros((2, len(q)))
    for i in range(len(q)):
        jac[0, i] = -np.sum(lengths[i:] * np.sin(phi[i:]))
        jac[1, i] = np.sum(lengths[i:] * np.cos(phi[i:]))
    return jac


def loop_measure(spec: EntropySpec, robot) -> tuple[float, float, float]:
    """(entropy, ci95, rms action norm), one configuration at a time."""
    lengths, n, dt, limit = robot.link_lengths, robot.n, robot.control_dt, robot.action_limits
    config_rng = np.random.default_rng(spec.seed)
    noise_rng = np.random.default_rng([spec.seed, 1])
    configs = [config_rng.uniform(-np.pi, np.pi, size=n) for _ in range(spec.configs)]
    entropies: list[float] = []
    squared_norms: list[np.ndarray] = []
    power = float(spec.power or 0.0)  # (a Jacobian method has one)
    for q in configs:
        if spec.method == "joint":
            actions = math.sqrt(spec.norm / n) * noise_rng.standard_normal((spec.samples, n))
        else:
            jac = planar_jacobian(q, lengths)
            u, s, vt = np.linalg.svd(jac)
            s = np.maximum(s, SINGULAR_FLOOR)
            k = len(s)
            method = vt[:k].T @ np.diag(s**power) @ u[:, :k].T  # J_p† = V P S^p Uᵀ
            task_std = math.sqrt(spec.norm / np.sum(s ** (2 * power)))
            actions = (task_std * noise_rng.standard_normal((spec.samples, 2))) @ method.T
        actions = np.clip(actions, -limit, limit)
        squared_norms.append(np.sum(actions**2, axis=1))
        positions = planar_fk(q + dt * actions, lengths)
        covariance = np.cov(positions, rowvar=False)
        entropies.append(0.5 * math.log(np.linalg.det(2 * math.pi * math.e * covariance)))
    values = np.array(entropies)
    half = stats.t.ppf(0.975, len(values) - 1) * stats.sem(values)
    return float(values.mean()), float(half), float(np.sqrt(np.mean(np.concatenate(squared_norms))))


# --- timing ---------------------------------------------------------------------------------


def best_of(function: Callable[[], T], repeats: int = REPEATS) -> tuple[float, T]:
    timings = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        timings.append(time.perf_counter() - start)
    return min(timings), result


def cli_wall_time() -> float:
    taskexp = Path(sys.executable).with_name("taskexp")
    command = [str(taskexp)] if taskexp.exists() else [sys.executable, "-m", "taskexp.cli.main"]
    env = {k: v for k, v in os.environ.items() if k != "TASKEXP_DB"}
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        done = subprocess.run([*command, "entropy", "--power", "-1..2"], cwd=folder, env=env, capture_output=True,
                              text=True)
        wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"taskexp entropy failed:\n{done.stderr}")
    return wall


def main() -> None:
    robot = load("planar4")
    all_specs = specs()
    batched_time, batched = best_of(lambda: [measure(spec, robot) for spec in all_specs])
    loop_time, looped = best_of(lambda: [loop_measure(spec, robot) for spec in all_specs])

    print(f"local entropy, {ENV}, {CONFIGS} configs x {SAMPLES} samples, E|u|^2 = {NORM}, "
          f"joint + powers {POWERS[0]:g}..{POWERS[-1]:g} step 0.5 ({len(all_specs)} rows)")
    print(f"{'method':>10} {'power':>6} {'batched':>10} {'loop':>10} {'|diff|':>9} {'ci95':>7}")
    worst = 0.0
    for spec, row, (entropy, ci95, rms) in zip(all_specs, batched, looped, strict=True):
        assert row.entropy is not None and row.ci95 is not None and row.rms_action_norm is not None  # (finite)
        diff = abs(row.entropy - entropy)
        worst = max(worst, diff, abs(row.ci95 - ci95), abs(row.rms_action_norm - rms))
        power = "-" if spec.power is None else f"{spec.power:g}"
        print(f"{spec.method:>10} {power:>6} {row.entropy:10.5f} {entropy:10.5f} {diff:9.1e} {row.ci95:7.4f}")
    agree = worst < 1e-8
    print(f"agreement: max |difference| of entropy, ci95 and RMS norm = {worst:.1e} "
          f"({'identical up to rounding' if agree else 'MISMATCH'})")
    print(f"batched (taskexp.exploration.measure): {batched_time * 1e3:8.1f} ms  (best of {REPEATS})")
    print(f"per-configuration Python loop:         {loop_time * 1e3:8.1f} ms  (best of {REPEATS})")
    print(f"speed-up: {loop_time / batched_time:.1f}x")
    wall = cli_wall_time()
    print(f"`taskexp entropy --power -1..2` in a fresh temp dir (subprocess, start-up included): "
          f"{wall:.2f} s (target < 3 s: {'met' if wall < 3 else 'MISSED'})")
    if not agree:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
