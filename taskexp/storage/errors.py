"""Errors of the results database (all :class:`~taskexp.errors.TaskexpError`, one line each)."""

from __future__ import annotations

from taskexp.errors import TaskexpError


class DatabaseRefusedError(TaskexpError):
    """A file that is not a taskexp database (or of a newer schema): refused, left untouched."""


class MissingDatabaseError(TaskexpError):
    """A read-only open found no database (no file, or an empty one)."""


class DamagedDatabaseError(TaskexpError):
    """The database fails ``PRAGMA quick_check`` or cannot be read."""


class DatabaseLockedError(TaskexpError):
    """Another process held the database's write lock for longer than the retry budget."""


class JobStateError(TaskexpError):
    """A job cannot make the requested transition (e.g. it is already done)."""


class UnstoredResultsError(TaskexpError):
    """Finished jobs whose results could not be stored (named in the message)."""
