"""The artifact store: content-addressed files beside the results database (trained policies).

A file's name is the SHA-256 of its bytes, so the same content always gets the same name and
concurrent writers of it are harmless; every file is written to a temporary name in the store
and moved into place with :func:`os.replace` (atomic), so a reader sees a whole file or none.
A job refers to its file by a result row (``policy``: ``sha256``, ``bytes``, ``format``, ...);
reading checks the checksum.

Where: ``$TASKEXP_ARTIFACTS`` (a folder) if set, else ``<stem>.artifacts/`` beside an SQLite file
(``results/taskexp.sqlite`` → ``results/taskexp.artifacts/``). A database without a file (an
in-memory SQLite, a server URL) has no store unless ``$TASKEXP_ARTIFACTS`` names one:
``taskexp train`` and ``sweep`` refuse to run there unless ``--no-save-policy``.

In flight (from a worker to the coordinating process) a ``policy`` row also carries the bytes
under :data:`BLOB`; :meth:`Database.finish_job` writes them here and stores the row without them.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from taskexp.errors import TaskexpError
from taskexp.storage.atomic import atomic_file

ENV_VAR = "TASKEXP_ARTIFACTS"
#: Key of the in-flight bytes of an artifact row (never stored in the database).
BLOB = "blob"
#: Result kind of the row that references a job's final policy.
POLICY = "policy"
_SHA256 = re.compile(r"[0-9a-f]{64}")


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def artifact_row(data: bytes, format: str, **meta) -> dict:
    """An in-flight artifact row's data: ``sha256``, ``bytes``, ``format``, ``meta`` and the bytes (:data:`BLOB`)."""
    return {"sha256": sha256(data), "bytes": len(data), "format": format, **meta, BLOB: data}


def store_folder(database_path: Path | None) -> Path | None:
    """The store of a database: ``$TASKEXP_ARTIFACTS``, else ``<stem>.artifacts`` beside its file, else ``None``."""
    configured = os.environ.get(ENV_VAR)
    if configured:
        return Path(configured).expanduser()
    if database_path is None:
        return None
    return database_path.with_name(database_path.stem + ".artifacts")


class ArtifactStore:
    """Content-addressed files in ``folder`` (created on the first write)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def path(self, digest: str) -> Path:
        if not _SHA256.fullmatch(digest):
            raise TaskexpError(f"{digest!r} is not a SHA-256 digest")
        return self.folder / digest

    def put(self, data: bytes) -> str:
        """Store ``data`` (atomically; a file of the same content is kept as it is); its SHA-256."""
        digest = sha256(data)
        target = self.path(digest)
        try:
            if target.is_file() and target.stat().st_size == len(data) and sha256(target.read_bytes()) == digest:
                return digest
            with atomic_file(target, prefix=f".{digest[:12]}-") as temporary, open(temporary, "wb") as file:
                file.write(data)
                file.flush()
                os.fsync(file.fileno())
        except OSError as exc:
            raise TaskexpError(f"cannot write artifact {target}: {exc.strerror or exc}") from None
        return digest

    def get(self, digest: str, size: int | None = None) -> bytes:
        """The bytes stored under ``digest``, checked against it (and ``size``)."""
        target = self.path(digest)
        try:
            data = target.read_bytes()
        except FileNotFoundError:
            raise TaskexpError(f"artifact {target} is missing") from None
        except OSError as exc:
            raise TaskexpError(f"cannot read artifact {target}: {exc.strerror or exc}") from None
        if sha256(data) != digest or (size is not None and len(data) != size):
            raise TaskexpError(f"artifact {target} is corrupt (checksum mismatch: {len(data):,} bytes with SHA-256 "
                               f"{sha256(data)[:12]}…, expected {digest[:12]}…)")
        return data
