"""Alembic environment of the study database.

The URL comes from the caller (``preflab.db.migrate`` passes it in the
config) or else from ``PREFLAB_DATABASE_URL``. Migrations run under a lock so
that two server processes starting together on one database do not both try
to apply them: an advisory lock on PostgreSQL, the write lock (BEGIN
IMMEDIATE) on SQLite.
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import Connection, text

from preflab.db.engine import Database
from preflab.db.models import Base
from preflab.settings import Settings

# An arbitrary constant naming PrefLab's migration lock on PostgreSQL.
_PG_MIGRATION_LOCK = 0x5052_4546_4C41_42


def _url() -> str:
    url = context.config.attributes.get("database_url")
    return url or Settings().database_url


def run_migrations_offline() -> None:
    context.configure(
        url=_url(), target_metadata=Base.metadata, literal_binds=True, render_as_batch=True
    )
    with context.begin_transaction():
        context.run_migrations()


def _sqlite_pragma(connection: Connection, statement: str) -> None:
    connection.connection.driver_connection.execute(statement)  # type: ignore[union-attr]


def run_migrations_online() -> None:
    database = Database(_url())
    try:
        engine = database.engine
        if database.dialect == "sqlite":
            engine = engine.execution_options(preflab_write=True)
        with engine.connect() as connection:
            if database.dialect == "postgresql":
                connection.execute(text("SELECT pg_advisory_lock(:k)"), {"k": _PG_MIGRATION_LOCK})
                connection.commit()
            if database.dialect == "sqlite":
                # SQLite alters a table by copying it and dropping the original, which a
                # table that other rows reference cannot survive with foreign keys
                # enforced; they are checked once the migrations are done instead. The
                # pragma only takes effect outside a transaction, hence the raw connection.
                _sqlite_pragma(connection, "PRAGMA foreign_keys=OFF")
            try:
                context.configure(
                    connection=connection,
                    target_metadata=Base.metadata,
                    render_as_batch=True,  # SQLite alters tables by copying them
                    compare_type=True,
                )
                with context.begin_transaction():
                    context.run_migrations()
                    if database.dialect == "sqlite":
                        broken = connection.exec_driver_sql("PRAGMA foreign_key_check").all()
                        if broken:
                            raise RuntimeError(
                                f"the migration left rows whose references are broken: {broken}"
                            )
            finally:
                if database.dialect == "sqlite":
                    _sqlite_pragma(connection, "PRAGMA foreign_keys=ON")
                if database.dialect == "postgresql":
                    connection.execute(
                        text("SELECT pg_advisory_unlock(:k)"), {"k": _PG_MIGRATION_LOCK}
                    )
                    connection.commit()
    finally:
        database.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
