"""Results database (SQLAlchemy 2 ORM): jobs, their configuration and their result rows."""

from taskexp.storage.database import Database, default_database_url, resolve_database_url
from taskexp.storage.models import SCHEMA_VERSION, Job, Result

__all__ = ["SCHEMA_VERSION", "Database", "Job", "Result", "default_database_url", "resolve_database_url"]
