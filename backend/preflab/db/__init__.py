"""The study database: SQLAlchemy models, engines and sessions, migrations."""

from preflab.db.engine import Database, make_engine

__all__ = ["Database", "make_engine"]
