"""The console's server side, without a browser: pages and static files with their security headers, the
vendored files against VENDOR.md, no inline script or style and no HTML injection in the scripts,
``GET /v1/session`` and ``GET /v1/diagnoses/{id}/record`` (scopes, assets, a safe Content-Disposition).

The pages in a real browser are tests/test_console_browser.py.
"""

from __future__ import annotations

import hashlib
import re
from html.parser import HTMLParser

import pytest

from tests.support import PROJECT_ROOT
from tests.support.service import post_record

ROOT = PROJECT_ROOT
STATIC = ROOT / "app" / "web" / "console" / "static"
VENDOR_MD = STATIC / "vendor" / "VENDOR.md"
PAGES = (
    "/console",
    "/console/",
    "/console/upload",
    "/console/reference",
    "/console/assets/WTG-01",
    "/console/diagnoses/dg_x",
)


def test_vendored_files_are_the_ones_vendor_md_names():
    rows = [
        line.split("|")[1:-1]
        for line in VENDOR_MD.read_text().splitlines()
        if line.startswith("| ") and not line.startswith("| package") and not line.startswith("|---")
    ]
    assert rows, "VENDOR.md lists no file"
    listed = set()
    for package, version, licence, name, size, digest in (tuple(c.strip() for c in row) for row in rows):
        path = STATIC / "vendor" / name
        data = path.read_bytes()
        assert len(data) == int(size), f"{name}: {len(data)} bytes, VENDOR.md says {size}"
        assert hashlib.sha256(data).hexdigest() == digest, f"{name} is not the file of {package} {version}"
        assert licence in ("MIT", "OFL-1.1"), licence
        listed.add(path)
    on_disk = {p for p in (STATIC / "vendor").rglob("*") if p.is_file() and p.name != "VENDOR.md"}
    assert on_disk == listed, f"vendored files not in VENDOR.md: {sorted(map(str, on_disk - listed))}"


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.found: list[tuple[str, dict]] = []
        self.inline_script = False

    def handle_starttag(self, tag, attrs):
        self.found.append((tag, dict(attrs)))

    def handle_data(self, data):
        if self.found and self.found[-1][0] == "script" and data.strip():
            self.inline_script = True


def test_the_shell_has_no_inline_script_style_or_remote_resource():
    parser = _Tags()
    parser.feed((STATIC / "index.html").read_text())
    assert not parser.inline_script
    for tag, attrs in parser.found:
        assert tag != "style"
        assert "style" not in attrs, (tag, attrs)
        assert not any(name.startswith("on") for name in attrs), (tag, attrs)
        for name in ("src", "href"):
            if name in attrs:
                assert attrs[name].startswith(("/", "#")), f"{tag} {name}={attrs[name]!r} is not this service"


def test_the_shell_preloads_every_module_the_console_imports():
    """The module graph is three deep (main.js, the pages, charts.js): without ``modulepreload`` each level waited
    for the one before (revalidated on every load), about 250 ms of the fleet page's 2 s budget on the project's
    machine (benchmarks/fleet_console.py)."""
    parser = _Tags()
    parser.feed((STATIC / "index.html").read_text())
    preloaded = {a["href"] for tag, a in parser.found if tag == "link" and a.get("rel") == "modulepreload"}
    modules = {f"/console/static/js/{p.relative_to(STATIC / 'js').as_posix()}" for p in (STATIC / "js").rglob("*.js")}
    assert preloaded == modules - {"/console/static/js/main.js"}


def test_scripts_never_build_html_from_strings():
    """Values from records and keys reach the page only as text nodes (dom.js ``h``), never as markup."""
    forbidden = re.compile(r"\.innerHTML|\.outerHTML|insertAdjacentHTML|document\.write|\beval\(|new Function\(")
    scripts = sorted((STATIC / "js").rglob("*.js"))
    assert len(scripts) >= 8
    for path in scripts:
        text = path.read_text()
        assert not forbidden.search(text), f"{path.name}: {forbidden.search(text).group(0)}"
        assert "http://" not in text.replace("http://www.w3.org/2000/svg", "") and "https://" not in text, (
            f"{path.name} names a remote address"
        )
    css = (STATIC / "console.css").read_text()
    assert "http" not in css and "@import" not in css


@pytest.fixture
def service(make_service, tmp_path):
    from app.access.keys import KeyStore

    keys_file = tmp_path / "keys.json"
    store = KeyStore(keys_file)
    keys = {
        "all": store.create("console-all", ["ingest", "read"], ["*"]),
        "one": store.create("console-one", ["read"], ["WTG-01"]),
        "ingest": store.create("console-ingest", ["ingest"], ["*"]),
    }
    with make_service(api_keys_file=keys_file) as client:
        client.keys = {k: {"Authorization": f"Bearer {v}"} for k, v in keys.items()}
        yield client


def test_pages_and_static_files_carry_the_security_headers(service):
    answer = service.get("/", follow_redirects=False)
    assert answer.status_code == 302 and answer.headers["location"] == "/console/"
    for path in (
        *PAGES,
        "/console/static/js/main.js",
        "/console/static/console.css",
        "/console/static/vendor/uplot/uPlot.iife.min.js",
        "/console/static/vendor/fonts/ibm-plex-sans-latin-400-normal.woff2",
    ):
        answer = service.get(path)  # no key: the pages themselves are public, the data is not
        assert answer.status_code == 200, path
        csp = answer.headers["content-security-policy"]
        for directive in (
            "default-src 'none'",
            "script-src 'self'",
            "style-src 'self'",
            "connect-src 'self'",
            "frame-ancestors 'none'",
            "base-uri 'none'",
            "form-action 'self'",
        ):
            assert directive in csp, (path, directive)
        assert "unsafe-inline" not in csp and "unsafe-eval" not in csp
        assert answer.headers["x-content-type-options"] == "nosniff"
        assert answer.headers["x-frame-options"] == "DENY"
        assert answer.headers["referrer-policy"] == "no-referrer"
    assert service.get("/console/static/js/main.js").headers["content-type"].startswith("text/javascript")
    assert service.get("/console/").headers["content-type"].startswith("text/html")
    missing = service.get("/console/no-such-page")
    assert missing.status_code == 404 and "main.js" in missing.text  # the shell says "no such page"
    assert service.get("/console/static/nope.js").status_code == 404
    assert "content-security-policy" not in service.get("/healthz").headers  # the API is left as it was
    assert "set-cookie" not in {k.lower() for k in service.get("/console/").headers}


def test_session_names_the_key_its_scopes_and_assets(service):
    assert service.get("/v1/session").status_code == 401
    assert service.get("/v1/session", headers={"Authorization": "Bearer ps_nope"}).status_code == 401
    one = service.get("/v1/session", headers=service.keys["one"])
    assert one.status_code == 200
    assert one.json() == {"name": "console-one", "scopes": ["read"], "assets": ["WTG-01"], "open": False}
    # any valid key, even one without read
    assert service.get("/v1/session", headers=service.keys["ingest"]).json()["scopes"] == ["ingest"]


def test_session_in_an_open_service(make_service):
    with make_service() as client:
        assert client.get("/v1/session").json() == {
            "name": "local",
            "scopes": ["ingest", "read", "simulate", "admin"],
            "assets": ["*"],
            "open": True,
        }


def test_record_download_is_the_upload_under_a_safe_name(service, record_bytes):
    hostile = 'x"; filename=evil.sh\r\nSet-Cookie: a=b; \u00e9t\u00e9 <b>.npy'
    posted = post_record(service, record_bytes["npy_loose"], filename=hostile, headers=service.keys["all"])
    assert posted.status_code == 201, posted.text
    diagnosis_id = posted.json()["id"]
    path = f"/v1/diagnoses/{diagnosis_id}/record"

    answer = service.get(path, headers=service.keys["all"])
    assert answer.status_code == 200
    assert answer.content == record_bytes["npy_loose"]
    assert answer.headers["content-type"] == "application/octet-stream"
    assert answer.headers["x-content-type-options"] == "nosniff"
    disposition = answer.headers["content-disposition"]
    assert "\r" not in disposition and "\n" not in disposition and "set-cookie" not in answer.headers
    plain = re.fullmatch(r'attachment; filename="([^"]*)"; filename\*=UTF-8\'\'(\S+)', disposition)
    assert plain, disposition
    assert re.fullmatch(r"[A-Za-z0-9._ -]+", plain.group(1)), plain.group(1)
    from urllib.parse import unquote

    exact = unquote(plain.group(2))  # the name as the multipart body carried it (httpx escapes " and CR LF)
    assert exact.startswith("x") and exact.endswith("\u00e9t\u00e9 <b>.npy"), exact
    assert not any(c in exact for c in "\r\n/\\"), exact
    assert service.get(path, headers=service.keys["one"]).status_code == 200  # WTG-01 is granted

    other = post_record(
        service, record_bytes["npy_0"], asset_id="WTG-02", filename="../../etc/passwd", headers=service.keys["all"]
    ).json()["id"]
    refused = service.get(f"/v1/diagnoses/{other}/record", headers=service.keys["one"])
    assert refused.status_code == 403 and refused.headers["content-type"] == "application/problem+json"
    assert service.get(f"/v1/diagnoses/{other}/record", headers=service.keys["ingest"]).status_code == 403
    named = service.get(f"/v1/diagnoses/{other}/record", headers=service.keys["all"])
    assert named.headers["content-disposition"].startswith('attachment; filename="passwd"')
    assert service.get("/v1/diagnoses/dg_none/record", headers=service.keys["all"]).status_code == 404
    assert service.get(path).status_code == 401


def test_safe_filename_and_content_disposition():
    from app.web.routes.diagnoses import content_disposition, safe_filename

    assert safe_filename("C:\\logs\\wtg01.csv", "x") == "wtg01.csv"
    assert safe_filename("../../etc/passwd", "x") == "passwd"
    assert safe_filename("a\r\nb\x00c.npy", "x") == "abc.npy"
    assert safe_filename(".hidden", "x") == "hidden"
    assert safe_filename("", "dg_1.npy") == safe_filename(None, "dg_1.npy") == "dg_1.npy"
    assert (
        content_disposition('a"b\\c é.csv')
        == "attachment; filename=\"a_b_c _.csv\"; filename*=UTF-8''a%22b%5Cc%20%C3%A9.csv"
    )


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_png_spectra_open_on_the_evidence(service, record_bytes, monkeypatch):
    """Without fmax_hz a PNG shows 0..12.5 f_c (envelope) and f_m ± 8.5 f_c (spectrum); JSON keeps the whole band."""
    import app.web.plots

    drawn = []
    real = app.web.plots.render_spectrum_png

    def spy(freq, amp, lines, **kwargs):
        drawn.append((max(freq), kwargs.get("xlim_hz"), [line["label"] for line in lines]))
        return real(freq, amp, lines, **{**kwargs, "width_px": 400, "height_px": 300})

    monkeypatch.setattr(app.web.plots, "render_spectrum_png", spy)
    posted = post_record(service, record_bytes["npy_loose"], headers=service.keys["all"]).json()
    png = {**service.keys["all"], "Accept": "image/png"}
    base = f"/v1/diagnoses/{posted['id']}"
    for which in ("envelope", "spectrum"):
        assert service.get(f"{base}/{which}", headers=png).content.startswith(b"\x89PNG")
    (env_top, env_window, env_labels), (spec_top, spec_window, spec_labels) = drawn
    assert env_window == pytest.approx((0.0, 2.5)) and env_top <= 2.5 + 1e-9 and "3 f_c" in env_labels
    assert spec_window == pytest.approx((15.5, 18.9)) and "f_m" in spec_labels
    assert service.get(f"{base}/envelope?fmax_hz=3", headers=png).status_code == 200
    assert drawn[-1][1] is None and drawn[-1][0] <= 3.0  # fmax_hz given: as asked
    whole = service.get(f"{base}/envelope", headers=service.keys["all"]).json()
    assert whole["frequency_hz"][-1] > 2000  # JSON: the whole band, as before
