"""Files that appear whole or not at all: written to a temporary file beside their target, then renamed."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_file(target: Path, prefix: str) -> Iterator[str]:
    """A temporary path in ``target``'s folder (created if missing) for the block to write; moved onto
    ``target`` (mode 0644) when the block succeeds, removed when it fails (the exception goes on).

    :param target: the file to write.
    :param prefix: the temporary file's name prefix (hidden files start with ``.``).
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=target.parent)
    os.close(handle)
    try:
        yield temporary
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
