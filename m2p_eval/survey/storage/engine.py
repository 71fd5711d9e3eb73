"""The database engine and retries: SQLite files in WAL mode with queued (``BEGIN IMMEDIATE``)
write transactions, PostgreSQL by URL; and :func:`retried` for the writes that a concurrent
worker can make fail once.

:class:`StoreBase` holds what every part of the store shares: the engine, its clock and the
``meta`` table's settings.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import Engine

from m2p_eval.errors import InputError
from m2p_eval.survey.storage.clock import Clock, now, stamp_before, system_clock
from m2p_eval.survey.storage.tables import meta

T = TypeVar("T")


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite files get WAL and immediate (queued) write transactions."""
    if url.startswith("sqlite"):
        path = sa.engine.make_url(url).database
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = sa.create_engine(url, connect_args={"timeout": 30, "isolation_level": None})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_connection, _record) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _begin(connection) -> None:
            connection.exec_driver_sql("BEGIN IMMEDIATE")

        return engine
    try:
        return sa.create_engine(url, pool_pre_ping=True)
    except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as error:
        raise InputError(
            f"--db {url!r} is not a database URL SQLAlchemy can open ({error}); expected "
            "sqlite:///path or postgresql+psycopg://user@host/db."
        ) from None


def retried(
    action: Callable[[], T],
    errors: type[Exception] | tuple[type[Exception], ...],
    attempts: int = 5,
) -> T:
    """``action()``, tried again after a short wait when another worker's concurrent write made
    it fail with one of ``errors`` (the last failure is raised). The wait is real time: it lets
    the other worker's transaction finish."""
    for attempt in range(attempts):
        try:
            return action()
        except errors:
            if attempt == attempts - 1:
                raise
            time.sleep(0.1 * (attempt + 1))
    raise AssertionError("unreachable")


class StoreBase:
    """The engine, the clock every time rule reads, and the study's stored settings."""

    def __init__(self, engine: Engine, clock: Clock = system_clock) -> None:
        self.engine = engine
        self.postgres = engine.dialect.name == "postgresql"
        self.clock = clock

    def now(self) -> str:
        """The clock's time as a stored stamp."""
        return now(self.clock)

    def stamp_before(self, seconds: float) -> str:
        """The stamp of ``seconds`` before the clock's time."""
        return stamp_before(seconds, self.clock)

    def read_setting(self, key: str) -> str | None:
        with self.engine.begin() as conn:
            return conn.execute(sa.select(meta.c.value).where(meta.c.key == key)).scalar()

    def put_setting(self, key: str, value: str) -> None:
        """Store ``value`` under ``key``, replacing what was there (every worker writes the same)."""
        with self.engine.begin() as conn:
            updated = conn.execute(sa.update(meta).where(meta.c.key == key).values(value=value))
            if not updated.rowcount:
                try:
                    with conn.begin_nested():
                        conn.execute(sa.insert(meta).values(key=key, value=value))
                except sa.exc.IntegrityError:
                    pass  # another worker inserted it at the same moment

    def setting(self, key: str, default: str) -> str:
        """The stored value of ``key``, storing ``default`` first if there is none (race-free)."""
        value = self.read_setting(key)
        if value is not None:
            return value
        try:
            with self.engine.begin() as conn:
                conn.execute(sa.insert(meta).values(key=key, value=default))
        except sa.exc.IntegrityError:
            pass  # another worker stored its default first: that one holds
        return self.read_setting(key)
