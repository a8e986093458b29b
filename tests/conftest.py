"""Shared fixtures: real databases (a SQLite file; a temporary PostgreSQL database).

``database_url`` runs a test module on both backends: SQLite always, and the
PostgreSQL server on 127.0.0.1:5432 when it is reachable (else those runs
are skipped with the reason). Each module gets its own fresh database, and
PostgreSQL databases are dropped when the module ends. Tests that need a
database of their own use ``fresh_database_url``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from factories import postgres_available, sqlite_url, temporary_postgres_database

_PG_DOWN = (
    "PostgreSQL is not reachable on 127.0.0.1:5432 (start it with `pg_ctlcluster "
    "--skip-systemctl-redirect $(ls /etc/postgresql) main start`)"
)
_pg_state: dict[str, bool] = {}


def pytest_configure(config: pytest.Config) -> None:
    # Starlette nudges TestClient users towards another HTTP package; the
    # TestClient works as documented, so the nudge is only noise here.
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


def _require_postgres() -> None:
    if "up" not in _pg_state:
        _pg_state["up"] = postgres_available()
    if not _pg_state["up"]:
        pytest.skip(_PG_DOWN)


BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.fixture(scope="module", params=BACKENDS)
def database_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    """A fresh database for this module, on each backend in turn."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path_factory.mktemp("sqlite") / "preflab.db")
    else:
        _require_postgres()
        with temporary_postgres_database() as url:
            yield url


@pytest.fixture(params=BACKENDS)
def fresh_database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh database for this one test, on each backend in turn."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path / "preflab.db")
    else:
        _require_postgres()
        with temporary_postgres_database() as url:
            yield url


@pytest.fixture
def sqlite_database_url(tmp_path: Path) -> str:
    """A fresh SQLite file for this test only."""
    return sqlite_url(tmp_path / "preflab.db")
