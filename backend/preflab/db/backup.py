"""Backups of the study database, taken while the server keeps running."""

from __future__ import annotations

import os
import shlex
import shutil
import sqlite3
import subprocess
from contextlib import closing
from pathlib import Path

from sqlalchemy.engine import make_url

from preflab.errors import ConfigurationError, InvalidInput


def backup_database(database_url: str, out: Path) -> Path:
    """Copy the database to ``out`` (which must not exist); returns ``out``.

    SQLite: SQLite's online backup API gives one consistent snapshot even while
    the server writes; the copy is checked with ``PRAGMA integrity_check``,
    made self-contained (rollback journal, no WAL file) and only then renamed
    into place. PostgreSQL: ``pg_dump --format=custom``, with the password in
    the environment rather than on the command line.
    """
    if out.exists():
        raise InvalidInput(f"{out} exists; a backup never overwrites a file")
    out.parent.mkdir(parents=True, exist_ok=True)
    url = make_url(database_url)
    backend = url.get_backend_name()
    if backend == "sqlite":
        return _backup_sqlite(Path(url.database or ""), out)
    if backend == "postgresql":
        return _backup_postgres(database_url, out)
    raise ConfigurationError(f"no backup method for {backend} databases")


def _backup_sqlite(source: Path, out: Path) -> Path:
    if not source.is_file():
        raise InvalidInput(f"the SQLite database {source} does not exist")
    partial = out.with_name(f".{out.name}.partial")
    partial.unlink(missing_ok=True)
    try:
        with (
            closing(sqlite3.connect(source, timeout=30)) as src,
            closing(sqlite3.connect(partial)) as dst,
        ):
            src.backup(dst, pages=1024)
            dst.execute("PRAGMA journal_mode=DELETE")
            check = dst.execute("PRAGMA integrity_check").fetchone()
        if check != ("ok",):
            raise ConfigurationError(f"the backup of {source} failed its integrity check: {check}")
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)
    return out


def _backup_postgres(database_url: str, out: Path) -> Path:
    url = make_url(database_url)
    command = ["pg_dump", "--format=custom", "--no-password", f"--file={out}"]
    if url.host:
        command.append(f"--host={url.host}")
    if url.port:
        command.append(f"--port={url.port}")
    if url.username:
        command.append(f"--username={url.username}")
    command.append(url.database or "")
    if shutil.which("pg_dump") is None:
        raise ConfigurationError(
            "pg_dump is not installed (Debian: apt-get install postgresql-client); "
            f"run by hand: {shlex.join(command)}"
        )
    env = dict(os.environ)
    if url.password:
        env["PGPASSWORD"] = url.password
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        out.unlink(missing_ok=True)
        raise ConfigurationError(f"pg_dump failed: {done.stderr.strip()}")
    return out
