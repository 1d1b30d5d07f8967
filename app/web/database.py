"""The database as the routes reach it: off the event loop, a new session per call."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


class Database:
    """The database as the routes reach it, off the event loop: each call runs ``fn(session, *args)`` in a worker
    thread with a new session and returns what it returns. :meth:`write` takes a writer's session (on SQLite one
    writer at a time in this process: :class:`app.persistence.sessions.WriteSessions`)."""

    def __init__(self, readers: Callable[[], Any], writers: Callable[[], Any]):
        self._readers, self._writers = readers, writers

    async def read(self, fn: Callable[..., T], *args: Any) -> T:
        return await asyncio.to_thread(self._call, self._readers, fn, args)

    async def write(self, fn: Callable[..., T], *args: Any) -> T:
        return await asyncio.to_thread(self._call, self._writers, fn, args)

    @staticmethod
    def _call(sessions: Callable[[], Any], fn: Callable[..., T], args: tuple[Any, ...]) -> T:
        with sessions() as session:
            return fn(session, *args)
