"""Bringing a database to the schema this code needs (Alembic ``upgrade head``)."""

from __future__ import annotations

import logging
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine
from sqlalchemy.exc import SQLAlchemyError

from preflab import resources
from preflab.errors import DatabaseNotReady

log = logging.getLogger(__name__)


def migrations_dir() -> Path:
    """The Alembic scripts: a wheel's copy (preflab/_data/migrations), else the checkout's
    migrations/ folder (:func:`preflab.resources.shipped`)."""
    return resources.shipped("migrations")


def alembic_config(database_url: str) -> Config:
    config = Config()
    # '%' is the ini interpolation character: a folder's name may hold one.
    config.set_main_option("script_location", str(migrations_dir()).replace("%", "%%"))
    # Passed as an attribute, not an ini option, so '%' in a password needs no escaping.
    config.attributes["database_url"] = database_url
    return config


def head_revision() -> str:
    heads = ScriptDirectory.from_config(alembic_config("sqlite://")).get_heads()
    if len(heads) != 1:
        raise DatabaseNotReady(f"migrations in {migrations_dir()} have {len(heads)} heads: {heads}")
    return heads[0]


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def upgrade(database_url: str) -> None:
    """Apply all pending migrations (safe to run from several processes at once)."""
    try:
        command.upgrade(alembic_config(database_url), "head")
    except SQLAlchemyError as exc:
        raise DatabaseNotReady(
            f"could not migrate the database {_redact(database_url)}: {exc}"
        ) from exc


def ensure_schema(engine: Engine, database_url: str, *, auto_migrate: bool) -> str:
    """Upgrade (``auto_migrate``) or check that the database is at the head revision."""
    head = head_revision()
    try:
        current = current_revision(engine)
    except SQLAlchemyError as exc:
        raise DatabaseNotReady(
            f"cannot reach the database {_redact(database_url)}: {exc.__class__.__name__}: "
            f"{str(exc).splitlines()[0]}"
        ) from exc
    if current == head:
        return head
    known = {
        rev.revision
        for rev in ScriptDirectory.from_config(alembic_config(database_url)).walk_revisions()
    }
    if current is not None and current not in known:
        raise DatabaseNotReady(
            f"the database {_redact(database_url)} is at revision {current}, which this "
            f"version of PrefLab does not know (its newest is {head}); it was written by a "
            "newer PrefLab: upgrade PrefLab instead"
        )
    if not auto_migrate:
        raise DatabaseNotReady(
            f"the database {_redact(database_url)} is at revision {current or 'none (empty)'} "
            f"but this code needs {head}; run `preflab db upgrade` (or start with "
            "PREFLAB_AUTO_MIGRATE=true)"
        )
    log.info("migrating %s from %s to %s", _redact(database_url), current, head)
    upgrade(database_url)
    return head


def _redact(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
