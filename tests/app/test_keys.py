"""API keys: hashed at rest, shown once, scopes and assets, constant-time verification, the CLI."""

from __future__ import annotations

import json
import stat

import pytest

from app.access.keys import KeyStore, KeyStoreError, key_digest, parse_assets, parse_scopes
from app.cli import main


def test_create_stores_only_the_digest(tmp_path):
    store = KeyStore(tmp_path / "keys.json")
    key = store.create("scada-wtg01", ("ingest", "read"), ("WTG-01",))
    assert key.startswith("ps_") and len(key) > 40
    text = (tmp_path / "keys.json").read_text()
    assert key not in text and key[3:] not in text
    assert key_digest(key) in text
    assert stat.S_IMODE((tmp_path / "keys.json").stat().st_mode) == 0o600
    assert [p.name for p in tmp_path.iterdir()] == ["keys.json"], "no temporary file left"


def test_verify_scopes_and_assets(tmp_path):
    store = KeyStore(tmp_path / "keys.json")
    ingest = store.create("a", ("ingest",), ("WTG-01",))
    admin = store.create("b", ("admin",), ("*",))
    entry = store.verify(ingest)
    assert entry.name == "a"
    assert entry.allows_scope("ingest") and not entry.allows_scope("read")
    assert entry.allows_asset("WTG-01") and not entry.allows_asset("WTG-02")
    boss = store.verify(admin)
    assert boss.allows_scope("simulate") and boss.allows_asset("anything")
    assert store.verify(ingest + "x") is None
    assert store.verify("") is None
    store.revoke("a")
    assert store.verify(ingest) is None and store.verify(admin).name == "b"


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda s: s.create("bad name", ("read",), ("*",)), "--name"),
        (lambda s: s.create("", ("read",), ("*",)), "--name"),
        (lambda s: s.create("ok", ("root",), ("*",)), "--scopes"),
        (lambda s: s.revoke("nobody"), "name"),
    ],
)
def test_bad_requests_name_the_field(tmp_path, call, field):
    with pytest.raises(KeyStoreError) as err:
        call(KeyStore(tmp_path / "keys.json"))
    assert err.value.field == field


def test_duplicate_name_and_parsing(tmp_path):
    store = KeyStore(tmp_path / "keys.json")
    store.create("dup", ("read",), ("*",))
    with pytest.raises(KeyStoreError):
        store.create("dup", ("read",), ("*",))
    assert parse_scopes("read, ingest,read") == ("ingest", "read")
    assert parse_assets("WTG-02,WTG-01,*") == ("*",)
    for bad in ("", "read,fly"):
        with pytest.raises(KeyStoreError):
            parse_scopes(bad)
    with pytest.raises(KeyStoreError):
        parse_assets("../etc/passwd")


def test_corrupt_file_is_an_error_not_an_empty_store(tmp_path):
    path = tmp_path / "keys.json"
    path.write_text("{not json")
    with pytest.raises(KeyStoreError) as err:
        KeyStore(path).verify("ps_x")
    assert err.value.field == "PLANETSCOPE_API_KEYS_FILE"


def test_cli_create_list_revoke(tmp_path, monkeypatch, capsys):
    path = tmp_path / "keys.json"
    monkeypatch.setenv("PLANETSCOPE_API_KEYS_FILE", str(path))
    assert main(["keys", "create", "--name", "eng", "--scopes", "ingest,read", "--assets", "*"]) == 0
    key = capsys.readouterr().out.split()[-1]  # the key is the last word
    assert KeyStore(path).verify(key).name == "eng"
    assert main(["keys", "list"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed == [
        {
            "id": KeyStore(path).load()[0].id,
            "name": "eng",
            "scopes": ["ingest", "read"],
            "assets": ["*"],
            "created_at": listed[0]["created_at"],
        }
    ]
    assert listed[0]["id"].startswith("key_")
    assert key not in json.dumps(listed)
    assert main(["keys", "revoke", "eng"]) == 0
    assert KeyStore(path).load() == []
    assert main(["keys", "create", "--name", "x", "--scopes", "fly"]) == 2
    assert "--scopes" in capsys.readouterr().err
    monkeypatch.delenv("PLANETSCOPE_API_KEYS_FILE")
    assert main(["keys", "list"]) == 2
