"""Shared fixtures: real databases (a SQLite file; a temporary PostgreSQL database).

``database_url`` runs a test module on both backends: SQLite always, and the
PostgreSQL server when it is reachable (else those runs are skipped with the
reason, or fail under ``make test``, which always provides a server). Each
module gets its own fresh database, and PostgreSQL databases are dropped when
the module ends. Tests that need a database of their own use
``fresh_database_url``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from factories import (
    require_postgres,
    sqlite_url,
    temporary_postgres_database,
)


def pytest_configure(config: pytest.Config) -> None:
    # Starlette nudges TestClient users towards another HTTP package; the
    # TestClient works as documented, so the nudge is only noise here.
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.fixture(scope="module", params=BACKENDS)
def database_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    """A fresh database for this module, on each backend in turn."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path_factory.mktemp("sqlite") / "preflab.db")
    else:
        require_postgres()
        with temporary_postgres_database() as url:
            yield url


@pytest.fixture(params=BACKENDS)
def fresh_database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh database for this one test, on each backend in turn."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path / "preflab.db")
    else:
        require_postgres()
        with temporary_postgres_database() as url:
            yield url


@pytest.fixture
def sqlite_database_url(tmp_path: Path) -> str:
    """A fresh SQLite file for this test only."""
    return sqlite_url(tmp_path / "preflab.db")
