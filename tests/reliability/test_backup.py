"""Backups: ``preflab db backup OUT`` and the documented restore (docs/deployment.md).

SQLite: the backup is taken with the online backup API while a pilot is
writing, and again once it is done; each copy passes SQLite's integrity check
and ``preflab verify``; the online copy holds a consistent prefix of the live
data; the final copy, restored as the deployment guide says, serves exports
identical to the original's.

PostgreSQL: the command runs pg_dump (custom format); the guide's pg_restore
into a new database gives identical exports.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from factories import (
    ADMIN_TOKEN,
    require_postgres,
    sqlite_url,
    temporary_postgres_database,
)
from reliability_support import create_study, pilot_config, two_trial_protocol

from preflab.services.export import TABLE_NAMES as TABLES

pytestmark = [pytest.mark.slow, pytest.mark.both_backends]


def _preflab(server: Any, *args: str, database_url: str | None = None) -> Any:
    env = {**os.environ, **server.environment()}
    if database_url is not None:
        env["PREFLAB_DATABASE_URL"] = database_url
    return subprocess.run(
        [sys.executable, "-m", "preflab.cli", *args],
        env=env,
        cwd=server.workdir,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _exports(url: str, study_id: int) -> dict[str, str]:
    import httpx

    headers = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    return {
        t: httpx.get(f"{url}/api/v1/studies/{study_id}/export/{t}.csv", headers=headers).text
        for t in TABLES
    }


def _verify(server: Any, study_id: int, database_url: str) -> None:
    done = _preflab(server, "verify", str(study_id), database_url=database_url)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "MISMATCH" not in done.stdout


def test_sqlite_online_backup_and_restore(tmp_path: Path, start_server: Any) -> None:
    from preflab.pilot import PilotRun

    live_db = tmp_path / "live" / "preflab.db"
    server = start_server(sqlite_url(live_db))
    study = create_study(server.url, two_trial_protocol(min_iterations=2, max_iterations=4))
    # People who pause (mean 250 ms per action) keep writing for several seconds,
    # so the backup below starts while rankings still arrive even on a busy machine.
    run = PilotRun(
        pilot_config(
            server.url,
            study["id"],
            participants=6,
            concurrency=6,
            finish="never",
            seed=2,
            think_ms=250.0,
        )
    )
    thread = threading.Thread(target=run.run, daemon=True)
    thread.start()
    while run.n_acked < 8:
        assert thread.is_alive()
        time.sleep(0.01)

    online = tmp_path / "backups" / "online.db"
    done = _preflab(server, "db", "backup", str(online))  # while the pilot writes
    assert done.returncode == 0, done.stderr
    assert str(online) in done.stdout
    thread.join(timeout=300)
    assert not thread.is_alive()

    # Refuses to overwrite an existing file.
    again = _preflab(server, "db", "backup", str(online))
    assert again.returncode != 0 and "exists" in again.stderr

    final = tmp_path / "backups" / "final.db"
    assert _preflab(server, "db", "backup", str(final)).returncode == 0
    original = _exports(server.url, study["id"])
    server.stop()

    for copy in (online, final):
        with sqlite3.connect(copy) as conn:
            assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        _verify(server, study["id"], sqlite_url(copy))
    live_rankings = _rows(live_db, "SELECT client_event_id, ranking FROM rankings")
    online_rankings = _rows(online, "SELECT client_event_id, ranking FROM rankings")
    assert 8 <= len(online_rankings) < len(live_rankings)
    assert online_rankings <= live_rankings  # a consistent snapshot of what was stored

    # The documented restore: the backup file becomes the database file.
    restored_db = tmp_path / "restored" / "preflab.db"
    restored_db.parent.mkdir()
    shutil.copy2(final, restored_db)
    restored = start_server(sqlite_url(restored_db))
    assert _exports(restored.url, study["id"]) == original


def _rows(db: Path, sql: str) -> set[tuple[Any, ...]]:
    with sqlite3.connect(db) as conn:
        return set(conn.execute(sql).fetchall())


@pytest.mark.postgres
def test_postgres_backup_with_pg_dump_and_restore(tmp_path: Path, start_server: Any) -> None:
    from preflab.pilot import run_pilot

    require_postgres()
    if shutil.which("pg_dump") is None or shutil.which("pg_restore") is None:
        pytest.fail("pg_dump and pg_restore must be installed (Debian: postgresql-client)")
    with temporary_postgres_database("preflab_src") as source:
        server = start_server(source)
        study = create_study(server.url, two_trial_protocol(min_iterations=2, max_iterations=3))
        result = run_pilot(
            pilot_config(server.url, study["id"], participants=3, concurrency=3, seed=4)
        )
        assert result.errors == []
        dump = tmp_path / "preflab.dump"
        done = _preflab(server, "db", "backup", str(dump))
        assert done.returncode == 0, done.stderr
        assert dump.stat().st_size > 0
        original = _exports(server.url, study["id"])
        server.stop()
        with temporary_postgres_database("preflab_restored", migrated=False) as target:
            libpq = target.replace("postgresql+psycopg://", "postgresql://")
            restore = subprocess.run(
                ["pg_restore", "--no-owner", "--exit-on-error", "--dbname", libpq, str(dump)],
                capture_output=True,
                text=True,
                timeout=300,
            )
            assert restore.returncode == 0, restore.stderr
            restored = start_server(target)
            assert _exports(restored.url, study["id"]) == original
            restored.stop()
