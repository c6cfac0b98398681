"""Stable configuration hashes and provenance (package versions, git commit, the machine).

What decides whether a run reproduces bit for bit, besides the code and the package versions, is the
machine: the CPU (its vector units choose BLAS kernels), torch's BLAS and threading, numpy's BLAS
(:func:`machine_provenance`). A training job records it in its ``versions`` under ``machine`` (never in its
configuration or key): the worker that trains it sends a ``provenance`` row (:data:`PROVENANCE`), which
:meth:`~taskexp.storage.database.Database.finish_job` folds into the job's ``versions``.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from contextlib import suppress
from functools import lru_cache
from importlib import metadata
from pathlib import Path

#: Kind of the result row that carries :func:`machine_provenance` (folded into ``Job.versions["machine"]``).
PROVENANCE = "provenance"

PACKAGES = ("taskexp", "numpy", "scipy", "torch", "stable-baselines3", "gymnasium", "pybullet", "sqlalchemy")


def config_key(config: dict) -> str:
    """SHA-256 of the canonical JSON of ``config`` (sorted keys, no whitespace)."""
    canonical = json.dumps(config, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(canonical.encode()).hexdigest()


@lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on (read from metadata, no imports)."""
    versions = {}
    for name in PACKAGES:
        with suppress(metadata.PackageNotFoundError):
            versions[name] = metadata.version(name)
    return versions


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """Commit of the taskexp source tree, with ``-dirty`` if it has uncommitted changes."""
    source = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True,
                                timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=source,
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("-dirty" if dirty else "") if commit else None


def cpu_model() -> str | None:
    """The CPU's ``model name`` (``/proc/cpuinfo``), else :func:`platform.processor`, else ``None``."""
    import platform

    with suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            name, _, value = line.partition(":")
            if name.strip() == "model name" and value.strip():
                return value.strip()
    return platform.processor() or None


def torch_parallel() -> str:
    """A one-line summary of ``torch.__config__.parallel_info()``: the parallel backend and the libraries (MKL,
    oneDNN, OpenMP) as torch reports them, without thread counts and environment variables."""
    import torch

    lines = [line.strip() for line in torch.__config__.parallel_info().splitlines()]
    keep = [line for line in lines if line and not line.startswith(
        ("ATen/Parallel", "ATen parallel backend", "Environment variables", "at::", "omp_", "mkl_", "std::thread",
         "OMP_", "MKL_"))]
    backend = next((line.partition(":")[2].strip() for line in lines if line.startswith("ATen parallel backend")),
                   "")
    return "; ".join([f"backend {backend}" if backend else "backend ?", *keep])


def numpy_blas() -> str | None:
    """numpy's BLAS: what threadpoolctl finds loaded (if installed), else numpy's build configuration."""
    import importlib

    try:
        threadpool_info = importlib.import_module("threadpoolctl").threadpool_info
    except ImportError:
        threadpool_info = None
    if threadpool_info is not None:
        found = [f"{info.get('internal_api')} {info.get('version')} ({info.get('threading_layer', '?')}, "
                 f"{info.get('num_threads')} threads)" for info in threadpool_info() if info.get("user_api") == "blas"]
        if found:
            return "; ".join(found)
    import numpy as np

    with suppress(Exception):  # numpy < 1.26 has no mode="dicts"
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return " ".join(str(part) for part in (blas.get("name"), blas.get("version")) if part)
    return None


def machine_provenance() -> dict[str, str | int | None]:
    """What besides the code decides bit-exactness, as this process has it now: CPU model, torch's BLAS,
    parallel backend and threads (``torch.get_num_threads()``: the trainers run with 1), numpy's BLAS."""
    import platform
    import re

    import torch

    blas = re.search(r"BLAS_INFO=(\w+)", torch.__config__.show())
    return {"cpu": cpu_model(), "arch": platform.machine(), "torch_blas": blas.group(1) if blas else None,
            "torch_parallel": torch_parallel(), "torch_threads": torch.get_num_threads(),
            "torch_interop_threads": torch.get_num_interop_threads(), "numpy_blas": numpy_blas()}
