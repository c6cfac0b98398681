"""Results database (SQLAlchemy 2 ORM): jobs, their configuration and their result rows."""

from taskexp.storage.database import Claim, Database, default_database_url, resolve_database_url
from taskexp.storage.errors import (
    DamagedDatabaseError,
    DatabaseLockedError,
    DatabaseRefusedError,
    JobStateError,
    MissingDatabaseError,
    UnstoredResultsError,
)
from taskexp.storage.models import SCHEMA_VERSION, Job, Result

__all__ = [
    "SCHEMA_VERSION", "Claim", "DamagedDatabaseError", "Database", "DatabaseLockedError", "DatabaseRefusedError",
    "Job", "JobStateError", "MissingDatabaseError", "Result", "UnstoredResultsError", "default_database_url",
    "resolve_database_url",
]
