"""Content-addressed files in the data directory: raw records and simulated signals.

A record's bytes live at ``records/<sha[:2]>/<sha>``; the file is written to a
temporary name in the same folder, fsynced, renamed into place and the folder
fsynced, so that after a crash a file is either absent or whole. Equal
content is stored once.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably (fsync of the file, of its folder, and of the
    folder above when the folder is new, so that the new folder's entry survives a power loss too)."""
    created = not path.parent.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    if created:
        fsync_dir(path.parent.parent)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix="")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def sweep_temporary(root: Path, max_age_s: float = 3600.0) -> int:
    """Delete temporary files (``.tmp-*`` of :func:`atomic_write`, ``*.tmp`` of the template cache) older than
    ``max_age_s`` under ``root``: writes that a crash cut short. Returns how many."""
    import time

    removed = 0
    if not Path(root).is_dir():
        return 0
    cutoff = time.time() - max_age_s
    for path in [*Path(root).rglob(".tmp-*"), *Path(root).rglob("*.tmp")]:
        try:
            if path.is_file() and path.stat().st_mtime < cutoff:
                path.unlink()
                removed += 1
        except OSError:
            pass
    return removed


def writable(folder: Path) -> str | None:
    """None when ``folder`` exists (or can be made) and takes a file, else why not (for /readyz)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".ready-probe"
        probe.write_bytes(b"ok")
        probe.unlink()
        return None
    except OSError as exc:
        return f"not writable: {exc.strerror or exc}"


class RecordStore:
    """Raw uploads by SHA-256."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def path(self, sha256: str) -> Path:
        if len(sha256) != 64 or any(c not in "0123456789abcdef" for c in sha256):
            raise ValueError("not a sha256 hex digest")
        return self.root / sha256[:2] / sha256

    def put(self, data: bytes) -> str:
        """Store ``data`` (once per content) and return its SHA-256."""
        sha = hashlib.sha256(data).hexdigest()
        path = self.path(sha)
        if path.exists() and path.stat().st_size == len(data):
            return sha
        atomic_write(path, data)
        return sha

    def get(self, sha256: str) -> bytes:
        return self.path(sha256).read_bytes()

    def exists(self, sha256: str) -> bool:
        return self.path(sha256).exists()

    def usable(self) -> bool:
        """Whether the store can be written (for /readyz)."""
        return writable(self.root) is None
