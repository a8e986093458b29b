"""Shared fixtures: real databases (a SQLite file; a temporary PostgreSQL database).

``database_url`` runs a test module on SQLite, and where the module is marked
``both_backends`` also on the PostgreSQL server when it is reachable (else
those runs are skipped with the reason, or fail under ``make test``, which
always provides a server). Each
module gets its own fresh database, and PostgreSQL databases are dropped when
the module ends. Tests that need a database of their own use
``fresh_database_url``; tests of the migrations, ``empty_database_url``. The
migrated ones are copies of a template migrated once (see factories).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from factories import (
    migrated_sqlite,
    require_postgres,
    sqlite_url,
    temporary_postgres_database,
)


def pytest_configure(config: pytest.Config) -> None:
    # Starlette nudges TestClient users towards another HTTP package; the
    # TestClient works as documented, so the nudge is only noise here.
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Run database tests on SQLite, and also on PostgreSQL where the database matters.

    A module (or test) marked ``both_backends`` (claims, concurrency, migrations,
    export, stored types) gets its ``database_url`` and ``fresh_database_url`` on each
    backend in turn; the rest run on SQLite only, as the behaviour they test is the
    same on both.
    """
    both = metafunc.definition.get_closest_marker("both_backends") is not None
    for name, scope in (("database_url", "module"), ("fresh_database_url", "function")):
        if name in metafunc.fixturenames:
            metafunc.parametrize(name, BACKENDS if both else ["sqlite"], indirect=True, scope=scope)


@pytest.fixture(scope="module")
def database_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    """A fresh database for this module, on each backend in turn (migrated)."""
    if request.param == "sqlite":
        yield migrated_sqlite(tmp_path_factory.mktemp("sqlite") / "preflab.db")
    else:
        require_postgres()
        with temporary_postgres_database() as url:
            yield url


@pytest.fixture
def fresh_database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh database for this one test, on each backend in turn (migrated)."""
    if request.param == "sqlite":
        yield migrated_sqlite(tmp_path / "preflab.db")
    else:
        require_postgres()
        with temporary_postgres_database() as url:
            yield url


@pytest.fixture(params=BACKENDS)
def empty_database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh database without any schema, for tests of the migrations themselves."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path / "preflab.db")
    else:
        require_postgres()
        with temporary_postgres_database(migrated=False) as url:
            yield url


@pytest.fixture
def sqlite_database_url(tmp_path: Path) -> str:
    """A fresh SQLite file for this test only (migrated)."""
    return migrated_sqlite(tmp_path / "preflab.db")
