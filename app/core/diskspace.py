"""The free-space floor: below it the service takes no new writes (507) and is not ready; above it again, it is.

A full data disk used to answer 500 ("database or disk is full", ENOSPC) for uploads and baselines while
``/readyz`` said ready. Now:

- every POST or PUT under ``/v1`` that stores something (a record, a simulation, a template build, a
  baseline) is refused with 507 ``insufficient-storage`` and ``Retry-After`` while the free space of the data
  directory (and of the local blob store, when it lies elsewhere) is below ``PLANETSCOPE_MIN_FREE_MB``; reads,
  cancels and deletes (which free space) go on;
- ``/readyz`` reports ``disk`` not ok below the floor (503), so a balancer stops sending uploads;
- a write that still meets a full disk (ENOSPC, EDQUOT, SQLite's "database or disk is full", PostgreSQL's
  53100 disk_full) is 507 too, never a 500, and its transaction is rolled back as before.

The floor is read on every request, never latched: once space is freed the service takes writes again.
"""

from __future__ import annotations

import errno
import shutil
from pathlib import Path
from typing import Any

from fastapi import Request

from app.core.problems import Problem, problem_response

#: how long a client is told to wait before it retries a write refused for space [s]
RETRY_AFTER_S = 60
#: POST routes that store nothing (a pure computation): not refused for space
COMPUTE_ONLY = ("/v1/kinematics",)
DISK_FULL_ERRNOS = {errno.ENOSPC, errno.EDQUOT}


def storage_paths(settings: Any, blobs: Any = None) -> list[Path]:
    """The folders whose file systems hold what the service writes: the data directory and a local blob root."""
    paths = [Path(settings.data_dir)]
    root = getattr(blobs, "root", None)
    if root is not None and Path(root) != paths[0]:
        paths.append(Path(root))
    return paths


def free_bytes(paths: list[Path]) -> int | None:
    """The least free space of the file systems of ``paths`` [bytes] (the space an unprivileged writer may use);
    None when none can be measured."""
    frees = []
    for path in paths:
        probe = path
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        try:
            frees.append(shutil.disk_usage(probe).free)
        except OSError:
            continue
    return min(frees) if frees else None


def floor_problem(settings: Any, blobs: Any = None) -> str | None:
    """Why the free space is below the floor, or None when it is not."""
    free = free_bytes(storage_paths(settings, blobs))
    floor = settings.min_free_bytes
    if free is None or free >= floor:
        return None
    return f"{free / 2**20:.1f} MiB free, below the floor of {floor / 2**20:g} MiB (PLANETSCOPE_MIN_FREE_MB)"


def insufficient_storage(why: str) -> Problem:
    return Problem(
        507,
        f"the service's disk is too full to store this: {why}; nothing was stored. Retry after "
        f"{RETRY_AFTER_S} s, or ask the operator to free space",
        slug="insufficient-storage",
        headers={"Retry-After": str(RETRY_AFTER_S)},
    )


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` (or what it wraps) is a write that met a full disk."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS:
            return True
        text = str(exc).lower()
        if "database or disk is full" in text or "no space left on device" in text:
            return True
        if getattr(exc, "sqlstate", None) == "53100" or getattr(exc, "pgcode", None) == "53100":
            return True
        exc = getattr(exc, "orig", None) or exc.__cause__ or exc.__context__  # type: ignore[assignment]
    return False


def full_disk_problem(exc: BaseException) -> Problem | None:
    """The 507 of a write that met a full disk, for :func:`app.core.problems.install`; None for another error."""
    return insufficient_storage("a write met a full disk") if is_disk_full(exc) else None


def stores(method: str, path: str) -> bool:
    return method in ("POST", "PUT", "PATCH") and path.startswith("/v1/") and path.rstrip("/") not in COMPUTE_ONLY


class DiskFloorMiddleware:
    """507 for a storing request while the free space is below the floor (pure ASGI, before the body is read)."""

    def __init__(self, app: Any, settings: Any, blobs: Any = None):
        self.app = app
        self.settings = settings
        self.blobs = blobs

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] == "http" and stores(scope["method"], scope["path"]):
            why = floor_problem(self.settings, self.blobs)
            if why is not None:
                await problem_response(Request(scope), insufficient_storage(why))(scope, receive, send)
                return
        await self.app(scope, receive, send)
