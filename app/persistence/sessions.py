"""Sessions: the factory every reader and writer uses, which keeps the fleet table in step
(:func:`app.persistence.assets.keep_assets`), and the writers' sessions that SQLite serialises."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.persistence.assets import keep_assets


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions on ``engine``; each keeps the ``assets`` table in step with the diagnoses it writes
    (:func:`app.persistence.assets.keep_assets`)."""
    return keep_assets(sessionmaker(engine, expire_on_commit=False))


class WriteSessions:
    """Sessions for writing: with SQLite, one writer at a time in this process.

    SQLite lets one connection write at a time; a second one waits in its busy
    handler, which sleeps in steps of up to 100 ms. Taking a process-wide lock
    around each write transaction instead hands the database straight to the
    next writer (the load benchmark measured the difference). PostgreSQL has
    row locks and gets no lock here.
    """

    def __init__(self, engine: Engine):
        self._sessionmaker = make_sessionmaker(engine)
        self._lock = threading.RLock() if engine.dialect.name == "sqlite" else None

    @contextlib.contextmanager
    def __call__(self) -> Iterator[Session]:
        with self._lock if self._lock is not None else contextlib.nullcontext():
            with self._sessionmaker() as session:
                yield session
