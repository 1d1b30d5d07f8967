"""API keys: a JSON file of hashed keys with scopes and assets (docs/api.md, "Access").

The file is named by ``PLANETSCOPE_API_KEYS_FILE``. Entries hold a name, the
SHA-256 of the key (the key itself is shown once, at creation, and never
stored), the scopes and the assets the key may see. Keys are 256-bit random
tokens, so a plain SHA-256 is enough (no password stretching is needed for a
secret that cannot be guessed); verification compares digests in constant
time and touches every entry, so its duration does not tell which key was
close. Writes are atomic and the file is created with mode 0600.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import re
import secrets
import tempfile
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

from model.errors import InputError

SCOPES = ("ingest", "read", "simulate", "admin")
KEY_PREFIX = "ps_"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
_ASSET = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
_KEY_ID = re.compile(r"^key_[0-9a-f]{8,40}$")


class KeyStoreError(InputError):
    """A bad key-store request; ``field`` names the option."""


#: The prefix of every key id. Owners that are not keys ("local" of an open service, "internal:...") never
#: carry it, so no key can be taken for them whatever it is named.
KEY_ID_PREFIX = "key_"


def derived_key_id(digest: str) -> str:
    """The stable id of an entry written before ids existed: from its digest (which never changes)."""
    return KEY_ID_PREFIX + hashlib.sha256(("planetscope key id\n" + digest).encode()).hexdigest()[:20]


@dataclass(frozen=True)
class ApiKey:
    """One stored key: never the key itself, only its digest.

    ``id`` is the key's identity (job and idempotency ownership); ``name`` is a label for people and logs. A key
    re-created under a revoked key's name gets a new id, so it inherits nothing of the old key's.
    """

    name: str
    hash: str  # "sha256:<hex>"
    scopes: tuple[str, ...]
    assets: tuple[str, ...]  # ("*",) for every asset
    created_at: str
    id: str = ""  # "key_<hex>"; derived from the digest for entries written without one

    def __post_init__(self) -> None:
        if not self.id:
            object.__setattr__(self, "id", derived_key_id(self.hash))

    def allows_scope(self, scope: str) -> bool:
        return scope in self.scopes or "admin" in self.scopes

    def allows_asset(self, asset_id: str) -> bool:
        return "*" in self.assets or asset_id in self.assets


def key_digest(key: str) -> str:
    """The stored form of a key: ``sha256:<hex>``."""
    return "sha256:" + hashlib.sha256(key.encode("utf-8")).hexdigest()


def parse_scopes(text: str) -> tuple[str, ...]:
    scopes = tuple(s.strip() for s in text.split(",") if s.strip())
    unknown = [s for s in scopes if s not in SCOPES]
    if not scopes or unknown:
        raise KeyStoreError(
            "--scopes", f"give a comma-separated list of {', '.join(SCOPES)}; unknown: {unknown or 'none given'}"
        )
    return tuple(sorted(set(scopes), key=SCOPES.index))


def parse_assets(text: str) -> tuple[str, ...]:
    assets = tuple(a.strip() for a in text.split(",") if a.strip())
    if not assets:
        raise KeyStoreError("--assets", "give '*' or a comma-separated list of asset ids")
    if "*" in assets:
        return ("*",)
    bad = [a for a in assets if not _ASSET.match(a)]
    if bad:
        raise KeyStoreError("--assets", f"asset ids are letters, digits, '.', '_' and '-' (≤ 64); bad: {bad}")
    return tuple(sorted(set(assets)))


class KeyStore:
    """The keys file: create, list, revoke, verify."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    def load(self) -> list[ApiKey]:
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise KeyStoreError("PLANETSCOPE_API_KEYS_FILE", f"{self.path} cannot be read: {exc}") from None
        if not text.strip():
            return []  # an empty file is a file with no keys
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise KeyStoreError(
                "PLANETSCOPE_API_KEYS_FILE", f"{self.path} is not a readable keys file: {exc}"
            ) from None
        if not isinstance(doc, dict) or not isinstance(doc.get("keys"), list):
            raise KeyStoreError("PLANETSCOPE_API_KEYS_FILE", f"{self.path} must hold an object with a 'keys' list")
        out = []
        for entry in doc["keys"]:
            try:
                key_id = str(entry.get("id") or "")
                if key_id and not _KEY_ID.match(key_id):
                    raise TypeError("bad id")
                out.append(
                    ApiKey(
                        name=str(entry["name"]),
                        hash=str(entry["hash"]),
                        scopes=tuple(entry["scopes"]),
                        assets=tuple(entry["assets"]),
                        created_at=str(entry.get("created_at", "")),
                        id=key_id,
                    )
                )
            except (KeyError, TypeError):
                raise KeyStoreError("PLANETSCOPE_API_KEYS_FILE", f"{self.path} has a malformed entry") from None
        return out

    def _save(self, keys: Iterable[ApiKey]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"keys": [asdict(k) for k in keys]}
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self.path.name, suffix=".tmp")
        try:
            os.fchmod(fd, 0o600)
            with os.fdopen(fd, "w") as fh:
                json.dump(doc, fh, indent=2)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def create(self, name: str, scopes: Iterable[str], assets: Iterable[str]) -> str:
        """Add a key and return it: the only time the key exists in clear."""
        if not _NAME.match(name or ""):
            raise KeyStoreError("--name", "names are letters, digits, '.', '_' and '-' (≤ 64), starting alphanumeric")
        keys = self.load()
        if any(k.name == name for k in keys):
            raise KeyStoreError("--name", f"a key named {name!r} exists; revoke it first or choose another name")
        scopes = tuple(scopes)
        if not scopes or any(s not in SCOPES for s in scopes):
            raise KeyStoreError("--scopes", f"scopes are {', '.join(SCOPES)}")
        key = KEY_PREFIX + secrets.token_urlsafe(32)
        keys.append(
            ApiKey(
                name=name,
                hash=key_digest(key),
                scopes=tuple(scopes),
                assets=tuple(assets),
                created_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                id=KEY_ID_PREFIX + secrets.token_hex(10),
            )
        )
        self._save(keys)
        return key

    def revoke(self, name: str) -> None:
        keys = self.load()
        kept = [k for k in keys if k.name != name]
        if len(kept) == len(keys):
            raise KeyStoreError("name", f"no key named {name!r}")
        self._save(kept)

    def verify(self, key: str) -> ApiKey | None:
        """The entry of ``key``, or None; constant-time over every entry."""
        return match(self.load(), key)


def match(keys: Iterable[ApiKey], key: str) -> ApiKey | None:
    """The entry whose digest is ``key``'s, or None.

    Every entry is compared, with :func:`hmac.compare_digest` over equal-length
    digests, so the time taken does not tell which entry matched, or whether any did.
    """
    digest = key_digest(key or "")
    found = None
    for entry in keys:
        if hmac.compare_digest(entry.hash, digest):
            found = entry
    return found
