"""The database layer on both backends: schema from migrations, pragmas, time zones, locking."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, select, text

from preflab.db.engine import Database
from preflab.db.migrate import current_revision, ensure_schema, head_revision
from preflab.db.models import AdminToken, Base
from preflab.errors import DatabaseNotReady

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


@pytest.fixture
def db(empty_database_url: str):
    database = Database(empty_database_url)
    yield database
    database.dispose()


def test_migrations_build_exactly_the_models(db: Database) -> None:
    assert current_revision(db.engine) is None
    ensure_schema(db.engine, db.url, auto_migrate=True)
    assert current_revision(db.engine) == head_revision()
    tables = set(inspect(db.engine).get_table_names()) - {"alembic_version"}
    assert tables == set(Base.metadata.tables)
    with db.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    assert diff == [], f"models and migrations disagree: {diff}"
    # Running it again is a no-op.
    ensure_schema(db.engine, db.url, auto_migrate=True)


def test_named_values_outside_their_enums_are_refused_by_the_database(db: Database) -> None:
    """The migrated database holds the models' check constraints, value for value."""
    from sqlalchemy import CheckConstraint
    from sqlalchemy.exc import IntegrityError

    ensure_schema(db.engine, db.url, auto_migrate=True)
    reflected = inspect(db.engine)
    for table in Base.metadata.sorted_tables:
        declared = {c.name for c in table.constraints if isinstance(c, CheckConstraint)}
        found = {c["name"] for c in reflected.get_check_constraints(table.name)}
        assert declared <= found, f"{table.name}: migrations lack {declared - found}"
    with db.engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO studies (id, name, protocol_name, protocol_source, protocol_yaml, "
                "protocol, seed, domains, created_at, version, study_key) VALUES (1, 's', 'p', "
                "'f', 'y', '{}', 1, '{}', CURRENT_TIMESTAMP, 0, 'k')"
            )
        )
    insert = (
        "INSERT INTO participants (study_id, number, label, token, token_hash, simulated, "
        "condition_key, condition_order, step, trial_position, created_at, version) VALUES "
        "(1, :n, :label, :token, :token, false, 'c', '{}', :step, 0, CURRENT_TIMESTAMP, 0)"
    )
    with db.engine.begin() as conn:
        for n, step in enumerate(("consent", "block_ranking", "done")):
            conn.execute(text(insert), {"n": n, "label": step, "token": step, "step": step})
    with pytest.raises(IntegrityError), db.engine.begin() as conn:
        conn.execute(text(insert), {"n": 9, "label": "x", "token": "x", "step": "rankings"})


def test_migrations_keep_existing_data_and_give_studies_links_and_sessions_outcomes(
    db: Database,
) -> None:
    """A populated database from revision 0005 migrates (tables that other rows reference
    are rebuilt on SQLite): studies get link keys, ended sessions their outcome
    (completed, declined), sessions under way none."""
    from alembic import command

    from preflab.db.migrate import alembic_config

    command.upgrade(alembic_config(db.url), "0005")
    with db.engine.begin() as conn:
        for study_id in (1, 2):
            conn.execute(
                text(
                    "INSERT INTO studies (id, name, protocol_name, protocol_source, "
                    "protocol_yaml, protocol, seed, domains, created_at, version) VALUES "
                    "(:id, 's', 'p', 'f', 'y', :protocol, 1, '{}', CURRENT_TIMESTAMP, 0)"
                ),
                {
                    "id": study_id,
                    "protocol": '{"counterbalancing": {"method": "balanced_latin_square"}}',
                },
            )
        for n, (done, declined) in enumerate([(True, False), (False, True), (False, False)]):
            conn.execute(
                text(
                    "INSERT INTO participants (study_id, number, label, token, token_hash, "
                    "simulated, condition_key, condition_order, step, trial_position, "
                    "created_at, version, completed_at, consent_declined_at) VALUES (1, :n, :n, "
                    ":t, :t, false, 'c', '{}', :step, 0, CURRENT_TIMESTAMP, 0, :done, :declined)"
                ),
                {
                    "n": n,
                    "t": f"token{n}",
                    "step": "done" if done or declined else "ranking",
                    "done": datetime(2026, 1, 1, tzinfo=UTC) if done else None,
                    "declined": datetime(2026, 1, 2, tzinfo=UTC) if declined else None,
                },
            )
        conn.execute(
            text(
                "INSERT INTO trials (id, participant_id, position, block_position, block_name, "
                "trial_index, algorithm, variant, domain, seed, status, iterations, "
                "state_version) SELECT 't_1', id, 0, 0, 'b', 0, 'cmaes', 'v', 'd', 1, 'active', "
                "0, 0 FROM participants WHERE number = 2"
            )
        )
    ensure_schema(db.engine, db.url, auto_migrate=True)
    with db.engine.connect() as conn:
        keys = [r[0] for r in conn.execute(text("SELECT study_key FROM studies ORDER BY id"))]
        outcomes = [
            tuple(r)
            for r in conn.execute(text("SELECT outcome, source FROM participants ORDER BY number"))
        ]
        enrolment = {r[0] for r in conn.execute(text("SELECT enrolment FROM studies"))}
    assert len(set(keys)) == 2 and all(len(k) >= 16 for k in keys)
    assert outcomes == [
        ("completed", "researcher"),
        ("declined", "researcher"),
        (None, "researcher"),
    ]
    assert enrolment == {"open"}
    with db.engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM trials")).scalar() == 1
        stored = [r[0] for r in conn.execute(text("SELECT protocol FROM studies"))]
    for protocol in stored:  # existing studies keep the design they began with
        data = json.loads(protocol) if isinstance(protocol, str) else protocol
        assert data["counterbalancing"] == {"method": "balanced_latin_square", "version": 1}


def test_an_outdated_database_is_refused_without_auto_migrate(db: Database) -> None:
    with pytest.raises(DatabaseNotReady) as info:
        ensure_schema(db.engine, db.url, auto_migrate=False)
    assert "none (empty)" in info.value.message and "preflab db upgrade" in info.value.message


def test_a_database_from_a_newer_version_is_refused(db: Database) -> None:
    ensure_schema(db.engine, db.url, auto_migrate=True)
    with db.engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = '9999_future'"))
    with pytest.raises(DatabaseNotReady) as info:
        ensure_schema(db.engine, db.url, auto_migrate=True)
    assert "9999_future" in info.value.message and "newer PrefLab" in info.value.message


def test_timestamps_come_back_aware_in_utc(db: Database) -> None:
    ensure_schema(db.engine, db.url, auto_migrate=True)
    local = datetime(2025, 3, 1, 14, 30, 15, 123000, tzinfo=timezone(timedelta(hours=2)))
    with db.write() as s:
        s.add(AdminToken(name="t", token_hash="a" * 64, created_at=local))
    with db.read() as s:
        stored = s.scalar(select(AdminToken.created_at))
    assert stored == local and stored.tzinfo is not None
    assert stored.utcoffset() == timedelta(0) and stored.hour == 12
    with pytest.raises(Exception, match="naive"), db.write() as s:
        s.add(AdminToken(name="n", token_hash="b" * 64, created_at=datetime(2025, 1, 1)))
        s.flush()


def test_a_failed_write_stores_nothing(db: Database) -> None:
    ensure_schema(db.engine, db.url, auto_migrate=True)
    with pytest.raises(RuntimeError), db.write() as s:
        s.add(AdminToken(name="t", token_hash="c" * 64, created_at=datetime.now(UTC)))
        s.flush()
        raise RuntimeError("boom")
    with db.read() as s:
        assert s.scalars(select(AdminToken)).all() == []


def test_sqlite_runs_in_wal_mode_with_foreign_keys(sqlite_database_url: str) -> None:
    database = Database(sqlite_database_url)
    try:
        ensure_schema(database.engine, sqlite_database_url, auto_migrate=True)
        with database.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert conn.exec_driver_sql("PRAGMA page_size").scalar() == 16384
            assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30000
    finally:
        database.dispose()


def test_sqlite_writers_queue_instead_of_failing(sqlite_database_url: str) -> None:
    """Two writers that both read first: BEGIN IMMEDIATE makes the second wait, not fail."""
    import threading

    database = Database(sqlite_database_url)
    try:
        ensure_schema(database.engine, sqlite_database_url, auto_migrate=True)
        errors: list[BaseException] = []
        barrier = threading.Barrier(4)

        def writer(i: int) -> None:
            try:
                barrier.wait()
                for j in range(10):
                    with database.write() as s:
                        s.scalars(select(AdminToken)).all()  # read, then write
                        s.add(
                            AdminToken(
                                name=f"{i}-{j}",
                                token_hash=f"{i:02d}{j:062d}",
                                created_at=datetime.now(UTC),
                            )
                        )
            except BaseException as exc:
                errors.append(exc)

        threads = [threading.Thread(target=writer, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors, errors
        with database.read() as s:
            assert len(s.scalars(select(AdminToken)).all()) == 40
    finally:
        database.dispose()


def test_state_parts_are_stored_uncompressed_on_postgresql(fresh_database_url: str) -> None:
    database = Database(fresh_database_url)
    try:
        ensure_schema(database.engine, fresh_database_url, auto_migrate=True)
        if database.dialect != "postgresql":
            pytest.skip("a PostgreSQL storage setting")
        with database.engine.connect() as conn:
            storage = conn.execute(
                text(
                    "SELECT attstorage FROM pg_attribute WHERE attrelid = "
                    "'optimizer_state_parts'::regclass AND attname = 'data'"
                )
            ).scalar()
        assert storage == "e"  # EXTERNAL: out of line, not compressed
    finally:
        database.dispose()


def test_backup_copies_a_live_database_and_never_overwrites(
    fresh_database_url: str, tmp_path: Path
) -> None:
    import shutil

    from preflab.db.backup import backup_database
    from preflab.errors import InvalidInput

    database = Database(fresh_database_url)
    try:
        ensure_schema(database.engine, fresh_database_url, auto_migrate=True)
        with database.write() as s:
            s.add(AdminToken(name="kept", token_hash="d" * 64, created_at=datetime.now(UTC)))
        if database.dialect == "postgresql" and shutil.which("pg_dump") is None:
            pytest.skip("pg_dump is not installed")
        out = tmp_path / "backups" / ("copy.db" if database.dialect == "sqlite" else "copy.dump")
        assert backup_database(fresh_database_url, out) == out
        assert out.stat().st_size > 0
        with pytest.raises(InvalidInput, match="exists"):
            backup_database(fresh_database_url, out)
        if database.dialect == "sqlite":
            copy = Database(f"sqlite:///{out}")
            try:
                with copy.read() as s:
                    assert s.scalars(select(AdminToken.name)).all() == ["kept"]
                assert current_revision(copy.engine) == head_revision()
            finally:
                copy.dispose()
            assert not list(out.parent.glob(".*partial"))
    finally:
        database.dispose()
