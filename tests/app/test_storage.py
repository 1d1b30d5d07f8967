"""The content-addressed record store and the sweep of interrupted writes."""

import hashlib
import os
import time

import pytest

from app.persistence.blobs import RecordStore, atomic_write, sweep_temporary


def test_put_is_content_addressed_and_idempotent(tmp_path):
    store = RecordStore(tmp_path / "records")
    sha = store.put(b"abc")
    assert sha == hashlib.sha256(b"abc").hexdigest()
    assert store.path(sha) == tmp_path / "records" / sha[:2] / sha
    assert store.put(b"abc") == sha and store.get(sha) == b"abc"
    assert [p.name for p in (tmp_path / "records").rglob("*") if p.is_file()] == [sha]
    with pytest.raises(ValueError):
        store.path("../../etc/passwd")


def test_sweep_removes_only_old_temporaries(tmp_path):
    old = tmp_path / "records" / "ab" / ".tmp-x1"
    new = tmp_path / "records" / "ab" / ".tmp-x2"
    bank = tmp_path / "templates" / "k.jsonabc.tmp"
    keep = tmp_path / "templates" / "k.json"
    for path in (old, new, bank, keep):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"1")
    past = time.time() - 7200
    for path in (old, bank, keep):
        os.utime(path, (past, past))
    assert sweep_temporary(tmp_path, max_age_s=3600) == 2
    assert not old.exists() and not bank.exists() and new.exists() and keep.exists()


def test_atomic_write_leaves_no_temporary(tmp_path):
    atomic_write(tmp_path / "a" / "b.bin", b"x" * 10)
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["b.bin"]
