"""Small hand-made results databases for the report and claim tests.

Runs are stored as raw ``train`` configurations (the readers' input), so the tests do not
depend on which methods the run configuration accepts.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from taskexp.storage import Database


def spread(center: float, n: int, sd: float = 1.0) -> np.ndarray:
    """``n`` values with mean ``center`` and sample standard deviation ``sd`` (deterministic)."""
    if n == 1:
        return np.array([float(center)])
    offsets = np.linspace(-1.0, 1.0, n)
    return center + sd * offsets / offsets.std(ddof=1)


def successes(k: int, n: int) -> list[bool]:
    return [True] * k + [False] * (n - k)


def train_config(env: str, method: str, std: float, nsr: float | None, seed: int, steps: int = 1000,
                 bias_init: str | None = None, power: float | None = None, trainer: str = "sb3") -> dict:
    return {"kind": "train", "env": env, "method": method, "std": std, "nsr": nsr,
            "power": (0.0 if nsr is not None else None) if power is None else power, "seed": seed, "steps": steps,
            "bias_init": bias_init, "trainer": trainer, "eval_episodes": 10, "curve_every": 5, "curve_episodes": 10,
            "hyperparameters": {"batch_size": 300}, "gamma": 0.99, "horizon": 300}


def add_runs(db: Database, env: str, method: str, std: float, nsr: float | None, *,
             performance: Sequence[float] | None = None, success: Sequence[bool] | None = None,
             norm: Sequence[float] | None = None,
             curves: Sequence[tuple[Sequence[float], Sequence[float]]] | None = None,
             bias_init: str | None = None, steps: int = 1000, power: float | None = None, first_seed: int = 0,
             trainer: str = "sb3", physics: str | None = None) -> None:
    """Store one finished run per seed; metrics not given get neutral values. ``physics`` is stored only where
    given (as ``taskexp train --physics mujoco`` stores it; PyBullet runs have no ``physics`` key)."""
    n = len(next(v for v in (performance, success, norm, curves) if v is not None))
    scores = np.full(n, 50.0) if performance is None else np.asarray(performance, dtype=float)
    won = [p > 40 for p in scores] if success is None else list(success)
    norms = np.full(n, 1.0) if norm is None else np.asarray(norm, dtype=float)
    for i in range(n):
        config = train_config(env, method, std, nsr, first_seed + i, steps, bias_init, power, trainer)
        if physics is not None:
            config["physics"] = physics
        rows: list[tuple[str, dict]] = [
            ("eval", {"mode": mode, "episodes": 10, "mean_return": 150.0 if won[i] else 10.0,
                      "performance": float(scores[i]), "success": bool(won[i]), "rms_action_norm": float(norms[i])})
            for mode in ("stochastic", "deterministic")]
        if curves is not None:
            step, values = curves[i]
            rows.append(("train_curve", {"step": list(map(float, step)), "mean_return": list(map(float, values)),
                                         "performance": list(map(float, values))}))
        job_id = db.start_job(config, seed=first_seed + i)
        db.finish_job(job_id, rows)


def add_entropy(db: Database, env: str, method: str, norm: float, entropy: float, ci95: float, *,
                power: float | None = None, nsr: float | None = None, scope: str = "local",
                norm_scaling: str | None = "mean", configs: int = 100) -> None:
    """Store one entropy row (``norm_scaling=None`` for joint/TAAS; leave it out to mimic an old row)."""
    config = {"kind": "entropy", "env": env, "method": method, "power": power, "nsr": nsr, "scope": scope,
              "norm": norm, "configs": configs, "samples": 100, "seed": 0,
              "horizon": 300 if scope == "global" else None, "bins": 400 if scope == "global" else None}
    if norm_scaling is not None:
        config["norm_scaling"] = norm_scaling
    row = {"method": method, "power": power, "nsr": nsr, "scope": scope, "norm": norm, "rms_action_norm": norm**0.5,
           "entropy": entropy, "ci95": ci95, "analytic": None}
    db.finish_job(db.start_job(config, seed=0), [("entropy", row)])
