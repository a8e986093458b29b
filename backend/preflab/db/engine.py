"""Engines and sessions for SQLite (the default) and PostgreSQL."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

from sqlalchemy import create_engine, event
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import Session, sessionmaker

# Execution option marking a connection that will write: on SQLite its
# transaction starts with BEGIN IMMEDIATE (taking the write lock up front)
# instead of BEGIN, so that a transaction which reads before it writes can
# never fail halfway with "database is locked" when another writer got in
# between; it waits (busy_timeout) instead.
_WRITE = "preflab_write"


def make_engine(url: str, **kwargs: Any) -> Engine:
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:":
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": 30},
            **kwargs,
        )
        _configure_sqlite(engine)
        return engine
    kwargs.setdefault("pool_pre_ping", True)
    # As many kept connections as request threads (anyio's 40), none beyond: an
    # overflow connection is closed when it is returned, and at a burst each new one
    # started a PostgreSQL backend again. At 1,000 participants with 2 workers a pool
    # of 10 plus 30 overflow cost PostgreSQL 5.5 ms of CPU per request, this 3.5 ms.
    kwargs.setdefault("pool_size", 40)
    kwargs.setdefault("max_overflow", 0)
    return create_engine(url, **kwargs)


def _configure_sqlite(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Let SQLAlchemy, not the sqlite3 module, decide when transactions begin
        # (the module would otherwise run SELECTs outside any transaction).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        # Larger pages suit the ~1 MB optimizer states written per ranking; this only
        # takes effect when the file is created (it must precede WAL mode).
        cursor.execute("PRAGMA page_size=16384")
        cursor.execute("PRAGMA journal_mode=WAL")  # readers never block the writer
        cursor.execute("PRAGMA synchronous=NORMAL")  # durable at WAL checkpoints; fast commits
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA busy_timeout=30000")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        immediate = connection.get_execution_options().get(_WRITE, False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


class Database:
    """An engine plus the two kinds of transaction the services use."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.engine = make_engine(url)
        self.dialect = self.engine.dialect.name
        self._read = sessionmaker(self.engine, expire_on_commit=False)
        self._write = sessionmaker(
            self.engine.execution_options(**{_WRITE: True}), expire_on_commit=False
        )
        # SQLite has one writer at a time, and a connection that finds the write
        # lock taken polls for it, sleeping up to 100 ms between tries. Queueing
        # this process's writers on a lock of its own instead hands the database
        # over as soon as the previous writer commits (at 50 concurrent
        # participants this was most of the ranking round trip's tail). Other
        # processes on the same file still meet the busy timeout.
        self._write_lock: threading.RLock | None = (
            threading.RLock() if self.dialect == "sqlite" else None
        )

    @contextmanager
    def read(self) -> Iterator[Session]:
        """A consistent snapshot for reading; anything written is discarded.

        Closing (not rolling back) ends it, so objects read keep their loaded
        attributes after the block, detached from the session.
        """
        with self._read() as session:
            yield session

    @contextmanager
    def write(self) -> Iterator[Session]:
        """A transaction committed when the block ends without an exception."""
        with (
            self._write_lock or nullcontext(),
            self._write() as session,
            session.begin(),
        ):
            yield session

    def dispose(self) -> None:
        self.engine.dispose()
