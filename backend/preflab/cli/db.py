"""``preflab db``: the database schema (migrations) and online backups."""

from __future__ import annotations

import argparse
from pathlib import Path

from preflab.cli import common


def register(subparsers: common.Subparsers) -> None:
    db = subparsers.add_parser("db", help="database schema")
    db_sub = db.add_subparsers(dest="db_command", metavar="ACTION", required=True)
    db_sub.add_parser("upgrade", help="apply pending migrations").set_defaults(handler=_db_upgrade)
    backup = db_sub.add_parser(
        "backup",
        help="copy the database to OUT while the server runs (SQLite: online backup API; "
        "PostgreSQL: pg_dump, custom format); never overwrites",
    )
    backup.add_argument(
        "out", type=Path, help="the backup file to write; must not exist (its folder is made)"
    )
    backup.set_defaults(handler=_db_backup)
    db_sub.add_parser("current", help="show the schema revision").set_defaults(handler=_db_current)


@common.guard
def _db_upgrade(args: argparse.Namespace) -> int:
    from preflab.db.migrate import head_revision, upgrade

    settings = common.settings()
    upgrade(settings.database_url)
    print(f"{common.redacted(settings.database_url)} is at revision {head_revision()}")
    return 0


@common.guard
def _db_current(args: argparse.Namespace) -> int:
    from preflab.db.engine import Database
    from preflab.db.migrate import current_revision, head_revision

    settings = common.settings()
    db = Database(settings.database_url)
    try:
        current = current_revision(db.engine)
    finally:
        db.dispose()
    print(f"current: {current or 'none (empty database)'}; code needs: {head_revision()}")
    return 0


@common.guard
def _db_backup(args: argparse.Namespace) -> int:
    from preflab.db.backup import backup_database

    settings = common.settings()
    out = backup_database(settings.database_url, args.out)
    print(f"backed up {common.redacted(settings.database_url)} to {out}")
    return 0
