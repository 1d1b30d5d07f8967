"""Blobs: the records, simulation outputs and template banks that rows name, in a local folder or an S3 bucket.

One interface, two backends, chosen by ``PLANETSCOPE_BLOB_URL``:

- ``file:///folder`` (the default: the data directory) keeps today's layout, ``records/<sha[:2]>/<sha>``,
  ``simulations/<id>.<npy|csv|wav|json>``, ``templates/<key>.json``, each file written atomically
  (a temporary name, fsync, rename, fsync of the folder: :func:`atomic_write`);
- ``s3://bucket/prefix`` puts the same keys under ``prefix/`` in any S3-compatible store through boto3
  (endpoint from ``PLANETSCOPE_S3_ENDPOINT_URL`` or ``AWS_ENDPOINT_URL``; credentials and region from the
  usual ``AWS_*`` variables). An S3 PUT is atomic by itself: a reader sees the whole object or none.

Every writer puts the blob before it commits the row that names it, so a node that finds the row finds the
blob, whichever node wrote it.

Raw records are content-addressed (:class:`RecordStore`): a record's bytes live at
``records/<sha[:2]>/<sha>`` and equal content is stored once.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol
from urllib.parse import unquote, urlparse


# ---------------------------------------------------------------- durable local files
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


class BlobMissing(KeyError):
    """No blob under that key."""


class BlobStore(Protocol):
    url: str

    def put(self, key: str, data: bytes) -> None: ...

    def get(self, key: str) -> bytes: ...

    def delete(self, key: str) -> None: ...

    def size(self, key: str) -> int | None: ...

    def keys(self, prefix: str) -> list[str]: ...

    def stream(self, key: str, chunk_bytes: int = 2**20) -> Iterator[bytes]: ...

    def local_path(self, key: str) -> Path | None: ...

    def problem(self) -> str | None: ...


def _check_key(key: str) -> str:
    parts = key.split("/")
    if not key or key.startswith("/") or any(p in ("", ".", "..") for p in parts):
        raise ValueError(f"not a blob key: {key!r}")
    return key


class LocalBlobStore:
    """Blobs as files under ``root`` (the key is the relative path)."""

    def __init__(self, root: str | os.PathLike[str]):
        self.root = Path(root)
        self.url = self.root.resolve().as_uri()

    def path(self, key: str) -> Path:
        return self.root / _check_key(key)

    def put(self, key: str, data: bytes) -> None:
        atomic_write(self.path(key), data)

    def delete(self, key: str) -> None:
        self.path(key).unlink(missing_ok=True)

    def get(self, key: str) -> bytes:
        try:
            return self.path(key).read_bytes()
        except FileNotFoundError:
            raise BlobMissing(key) from None

    def size(self, key: str) -> int | None:
        try:
            return self.path(key).stat().st_size
        except FileNotFoundError:
            return None

    def keys(self, prefix: str) -> list[str]:
        base = self.root / prefix if prefix else self.root
        if not base.is_dir():
            return []
        return sorted(
            p.relative_to(self.root).as_posix()
            for p in base.rglob("*")
            if p.is_file() and not p.name.startswith(".tmp-") and not p.name.endswith(".tmp")
        )

    def stream(self, key: str, chunk_bytes: int = 2**20) -> Iterator[bytes]:
        try:
            fh = open(self.path(key), "rb")
        except FileNotFoundError:
            raise BlobMissing(key) from None
        with fh:
            while piece := fh.read(chunk_bytes):
                yield piece

    def local_path(self, key: str) -> Path | None:
        return self.path(key)

    def problem(self) -> str | None:
        return writable(self.root)


class S3BlobStore:
    """Blobs as objects ``<prefix>/<key>`` in ``bucket`` of an S3-compatible store."""

    def __init__(self, bucket: str, prefix: str = "", endpoint_url: str | None = None, client: Any = None):
        self.bucket = bucket
        self.prefix = prefix.strip("/")
        self.url = f"s3://{bucket}/{self.prefix}" if self.prefix else f"s3://{bucket}"
        if client is None:
            import boto3
            from botocore.config import Config

            client = boto3.client(
                "s3",
                endpoint_url=endpoint_url or os.environ.get("AWS_ENDPOINT_URL") or None,
                config=Config(retries={"max_attempts": 5, "mode": "standard"}, max_pool_connections=32),
            )
        self.client = client

    def _name(self, key: str) -> str:
        key = _check_key(key)
        return f"{self.prefix}/{key}" if self.prefix else key

    def put(self, key: str, data: bytes) -> None:
        self.client.put_object(Bucket=self.bucket, Key=self._name(key), Body=data)

    def delete(self, key: str) -> None:
        self.client.delete_object(Bucket=self.bucket, Key=self._name(key))  # no error when it is absent

    def _missing(self, exc: Exception) -> bool:
        code = str(getattr(exc, "response", {}).get("Error", {}).get("Code", ""))
        return code in ("NoSuchKey", "404", "NotFound")

    def get(self, key: str) -> bytes:
        from botocore.exceptions import ClientError

        try:
            body: bytes = self.client.get_object(Bucket=self.bucket, Key=self._name(key))["Body"].read()
            return body
        except ClientError as exc:
            if self._missing(exc):
                raise BlobMissing(key) from None
            raise

    def size(self, key: str) -> int | None:
        from botocore.exceptions import ClientError

        try:
            return int(self.client.head_object(Bucket=self.bucket, Key=self._name(key))["ContentLength"])
        except ClientError as exc:
            if self._missing(exc):
                return None
            raise

    def keys(self, prefix: str) -> list[str]:
        if prefix:
            _check_key(prefix.rstrip("/"))
        start = f"{self.prefix}/{prefix}" if self.prefix else prefix
        strip = len(self.prefix) + 1 if self.prefix else 0
        out = []
        for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=start):
            out += [item["Key"][strip:] for item in page.get("Contents", [])]
        return sorted(out)

    def stream(self, key: str, chunk_bytes: int = 2**20) -> Iterator[bytes]:
        from botocore.exceptions import ClientError

        try:
            body = self.client.get_object(Bucket=self.bucket, Key=self._name(key))["Body"]
        except ClientError as exc:
            if self._missing(exc):
                raise BlobMissing(key) from None
            raise
        try:
            yield from body.iter_chunks(chunk_bytes)
        finally:
            body.close()

    def local_path(self, key: str) -> Path | None:
        return None

    def problem(self) -> str | None:
        try:
            self.client.head_bucket(Bucket=self.bucket)
            return None
        except Exception as exc:  # noqa: BLE001 - reported by /readyz
            return f"unreachable: {type(exc).__name__}"


def open_blob_store(url: str | None, data_dir: str | os.PathLike[str], endpoint_url: str | None = None) -> BlobStore:
    """The blob store of ``PLANETSCOPE_BLOB_URL`` (None: the data directory); ValueError for another scheme."""
    if not url:
        return LocalBlobStore(data_dir)
    parsed = urlparse(url)
    if parsed.scheme == "file":
        if parsed.netloc not in ("", "localhost"):
            raise ValueError(f"a file:// blob URL names a local folder, not host {parsed.netloc!r}")
        return LocalBlobStore(unquote(parsed.path))
    if parsed.scheme == "s3":
        if not parsed.netloc:
            raise ValueError("an s3:// blob URL names its bucket: s3://bucket/prefix")
        return S3BlobStore(parsed.netloc, parsed.path, endpoint_url)
    raise ValueError(f"PLANETSCOPE_BLOB_URL takes file:// or s3://, not {parsed.scheme or url!r}")


def blob_store(settings: Any) -> BlobStore:
    """The blob store of a :class:`app.core.settings.Settings`."""
    return open_blob_store(settings.blob_url, settings.data_dir, settings.s3_endpoint_url)


# ---------------------------------------------------------------- template banks
def template_cache(blobs: BlobStore) -> Any:
    """The template cache over ``blobs``: the model's own folder cache for a local store (today's files,
    parsed banks kept by modification time), else :class:`BlobTemplateCache`."""
    from model.diagnosis.templates import TemplateCache

    if isinstance(blobs, LocalBlobStore):
        return TemplateCache(blobs.root / "templates")
    return BlobTemplateCache(blobs)


class BlobTemplateCache:
    """Template banks as blobs ``templates/<key>.json``, with the interface of
    :class:`model.diagnosis.templates.TemplateCache` that the service uses (``load``, ``store``, ``keys``).

    A bank's key names its content (gearbox, point, f_s, degrees, versions), so a parsed bank is kept in
    memory by key for the process's life."""

    def __init__(self, blobs: BlobStore):
        self.blobs = blobs
        self._memory: dict[str, Any] = {}

    def load(self, key: str) -> Any:
        from model.diagnosis.templates import TemplateBank
        from model.errors import InputError

        if key in self._memory:
            return self._memory[key]
        try:
            bank = TemplateBank.from_json(json.loads(self.blobs.get(f"templates/{key}.json")))
        except (BlobMissing, ValueError):
            return None
        except (KeyError, TypeError, InputError):
            return None
        if bank.key != key:
            return None
        self._memory[key] = bank
        return bank

    def store(self, bank: Any) -> None:
        from model.diagnosis.templates import _finite, _json_default

        doc = json.dumps(_finite(bank.to_json()), allow_nan=False, default=_json_default)
        self.blobs.put(f"templates/{bank.key}.json", doc.encode())

    def path(self, key: str) -> str:
        """Where the bank is (its URL in the store), for messages."""
        return f"{self.blobs.url}/templates/{key}.json"

    def keys(self) -> list[str]:
        return [k[len("templates/") : -len(".json")] for k in self.blobs.keys("templates/") if k.endswith(".json")]

    def banks(self) -> list[Any]:
        return [bank for bank in (self.load(k) for k in self.keys()) if bank is not None]


# ---------------------------------------------------------------- records
class RecordStore:
    """Raw uploads by SHA-256: blobs ``<sha[:2]>/<sha>`` under ``prefix`` of a blob store (above).

    ``RecordStore(folder)`` keeps them in that folder; ``RecordStore(blobs, "records/")`` in the service's
    blob store (the data directory's ``records/`` by default, or an S3 bucket)."""

    def __init__(self, root: Path | Any, prefix: str = ""):
        self.blobs = LocalBlobStore(root) if isinstance(root, str | os.PathLike) else root
        self.prefix = prefix

    def key(self, sha256: str) -> str:
        if len(sha256) != 64 or any(c not in "0123456789abcdef" for c in sha256):
            raise ValueError("not a sha256 hex digest")
        return f"{self.prefix}{sha256[:2]}/{sha256}"

    def path(self, sha256: str) -> Path | None:
        """The record's file when the store is a local folder (None for an object store)."""
        return self.blobs.local_path(self.key(sha256))

    def put(self, data: bytes) -> str:
        """Store ``data`` (once per content) and return its SHA-256. A file already there is touched: its
        modification time is the last post's, which :meth:`stale` reads."""
        sha = hashlib.sha256(data).hexdigest()
        key = self.key(sha)
        if self.blobs.size(key) == len(data):
            path = self.blobs.local_path(key)
            if path is None:
                return sha
            try:
                os.utime(path)
                return sha
            except FileNotFoundError:
                pass  # set aside by the orphan sweep meanwhile: written again
        self.blobs.put(key, data)
        return sha

    def delete(self, sha256: str) -> None:
        """Remove the record's bytes (nothing when they are gone already)."""
        self.blobs.delete(self.key(sha256))

    def stale(self, age_s: float) -> list[str]:
        """The records whose file was last written more than ``age_s`` ago [s] (a local store; an object store
        lists none: its orphans are not swept)."""
        if not isinstance(self.blobs, LocalBlobStore):
            return []
        root = self.blobs.root / self.prefix
        if not root.is_dir():
            return []
        cutoff = time.time() - age_s
        out = []
        for path in root.glob("??/*"):
            try:
                if len(path.name) == 64 and not path.name.startswith(".") and path.stat().st_mtime < cutoff:
                    out.append(path.name)
            except OSError:
                pass
        return sorted(out)

    def set_aside(self, sha256: str, still_orphan: Any) -> bool:
        """Delete an orphan record's file: renamed aside first, deleted when ``still_orphan()`` says so after
        the rename, else renamed back. True when it was deleted."""
        path = self.path(sha256)
        if path is None:
            return False
        aside = path.with_name(f".tmp-orphan-{sha256}")
        try:
            os.replace(path, aside)
        except FileNotFoundError:
            return False
        if still_orphan():
            aside.unlink(missing_ok=True)
            return True
        if path.exists():  # written again meanwhile by the post that keeps it
            aside.unlink(missing_ok=True)
        else:
            os.replace(aside, path)
        return False

    def get(self, sha256: str) -> bytes:
        """The record's bytes; :class:`BlobMissing` (a KeyError) when it is gone."""
        return self.blobs.get(self.key(sha256))

    def exists(self, sha256: str) -> bool:
        return self.blobs.size(self.key(sha256)) is not None

    def usable(self) -> bool:
        """Whether the store can be written (for /readyz)."""
        return self.blobs.problem() is None
