"""The console in a real browser: Debian's Chromium, headless, driven by Playwright, against a real
``planetscope serve`` on a loopback port.

The server has the session's warm template cache, a sync budget of 0 (every upload answers 202, so the
page follows the job), and a keys file: ``engineer`` (ingest, read, simulate on WTG-01 and WTG-02) and
``seed`` (every asset; it posts the history before the tests, WTG-09 among it). The tests sign in with
the engineer's key, read the fleet, upload a record and watch it reach its diagnosis, read the marked
envelope lines and zoom, read the causes card (in words, inside its border), run two reference
simulations side by side, and meet a 403 page for WTG-09.

Every request the browser makes goes through a Playwright route that lets only loopback addresses
through; any other is aborted and fails the test, as does any Content-Security-Policy violation or
uncaught script error. Each page checks that every control has a label and that its text has a
contrast of at least 4.5:1. Screenshots of every page go to ``$PLANETSCOPE_TEST_ARTIFACTS/console``
(default: the pytest temporary directory; the path is printed) — look at them.

Chromium is Debian's (``apt-get install chromium``; ``.ci/run`` installs it): Playwright's own browser
downloads cannot be reached. Without it these tests fail, as the PostgreSQL ones do without PostgreSQL.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from playwright.sync_api import expect

from tests.support import PROJECT_ROOT
from tests.support.process import Server

pytestmark = [pytest.mark.slow, pytest.mark.browser]

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--no-default-browser-check",
    "--disable-features=Translate,OptimizationHints,MediaRouter",
]
LOOPBACK = {"127.0.0.1", "localhost", "::1", "[::1]"}
VIEWPORT = {"width": 1400, "height": 900}
TIMEOUT_MS = 30_000
HOSTILE = "<svg/onload=window.__xss=1>"  # a csv column name (no blanks: they would split it)

# collects CSP violations and uncaught errors in every page, before its scripts run
INIT_SCRIPT = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
                          (e) => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));
"""

# every visible control has an accessible name: a <label>, aria-label(ledby) or, for a button, its text
UNLABELLED_JS = """
() => [...document.querySelectorAll('input, select, textarea, button')]
  .filter((el) => el.type !== 'hidden' && el.offsetParent !== null)
  .filter((el) => !((el.labels && el.labels.length) || el.getAttribute('aria-label')
                    || el.getAttribute('aria-labelledby') || (el.tagName === 'BUTTON' && el.textContent.trim())))
  .map((el) => el.outerHTML.slice(0, 120))
"""

# text elements whose colour has a contrast below 4.5:1 against the first opaque background behind them
CONTRAST_JS = """
() => {
  const rgb = (c) => { const m = c.match(/[\\d.]+/g).map(Number);
    return {r: m[0], g: m[1], b: m[2], a: m.length > 3 ? m[3] : 1}; };
  const lum = ({r, g, b}) => {
    const f = (v) => { v /= 255; return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; };
    return 0.2126 * f(r) + 0.7152 * f(g) + 0.0722 * f(b); };
  const background = (el) => { for (; el; el = el.parentElement) { const c = rgb(getComputedStyle(el).backgroundColor);
    if (c.a > 0.5) return c; } return {r: 255, g: 255, b: 255, a: 1}; };
  const bad = [];
  for (const el of document.querySelectorAll('body *')) {
    if (el.offsetParent === null || el.closest('.uplot, svg')) continue;
    if (![...el.childNodes].some((n) => n.nodeType === 3 && n.textContent.trim())) continue;
    const style = getComputedStyle(el);
    if (el.matches('input, textarea') && !el.value) continue;      // placeholders are hints, not content
    const fg = rgb(style.color), bg = background(el);
    const [hi, lo] = [lum(fg), lum(bg)].sort((a, b) => b - a);
    const ratio = (hi + 0.05) / (lo + 0.05);
    if (ratio < 4.5) {
      bad.push(`${el.tagName}.${el.className} "${el.textContent.trim().slice(0, 30)}" ${ratio.toFixed(2)}`);
    }
  }
  return bad;
}
"""


def _chromium() -> str:
    path = shutil.which("chromium")
    if path is None:
        pytest.fail("Debian's chromium is not installed (apt-get install chromium; .ci/run installs it)")
    return path


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> Path:
    root = os.environ.get("PLANETSCOPE_TEST_ARTIFACTS")
    folder = Path(root) / "console" if root else tmp_path_factory.mktemp("console-screenshots")
    folder.mkdir(parents=True, exist_ok=True)
    print(f"\nconsole screenshots: {folder}")
    return folder


def _post(client: httpx.Client, base: str, key: str, data: bytes, asset: str, at: str, name: str = "r.npy") -> str:
    metadata = {"asset_id": asset, "measured_at": at, "fs_hz": 5120, "speed_rpm": 12, "power_kw": 2000}
    answer = client.post(
        f"{base}/v1/diagnoses",
        headers={"Authorization": f"Bearer {key}"},
        files={"record": (name, data)},
        data={"metadata": json.dumps(metadata)},
    )
    assert answer.status_code in (201, 202), answer.text
    return answer.json().get("diagnosis_id") or answer.json()["id"]


@pytest.fixture(scope="module")
def console(tmp_path_factory, warm_data_dir, record_bytes):
    """(base URL, keys, seeded diagnosis ids): a real server with a history of four assets' diagnoses."""
    from app.access.keys import KeyStore

    root = tmp_path_factory.mktemp("console-server")
    shutil.copytree(warm_data_dir / "templates", root / "data" / "templates")
    store = KeyStore(root / "keys.json")
    keys = {
        "seed": store.create("seed", ["ingest", "read"], ["*"]),
        "engineer": store.create("engineer", ["ingest", "read", "simulate"], ["WTG-01", "WTG-02"]),
        "operator": store.create("operator", ["admin"], ["*"]),
    }
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
    env.update(
        {
            "PLANETSCOPE_DATA_DIR": str(root / "data"),
            "PLANETSCOPE_WORKERS": "2",
            "PLANETSCOPE_SYNC_BUDGET_S": "0",
            "PLANETSCOPE_API_KEYS_FILE": str(root / "keys.json"),
            "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": os.pathsep.join([str(PROJECT_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        }
    )
    server = Server(env, root / "serve.log")
    try:
        with httpx.Client(timeout=60) as client:
            server.wait_ready(client)
            base = server.base_url
            ids = {"WTG-09": _post(client, base, keys["seed"], record_bytes["npy_0"], "WTG-09", "2026-11-02T08:00:00Z")}
            for asset, at, which in (
                ("WTG-01", "2026-11-01T10:00:00Z", "npy_0"),
                ("WTG-01", "2026-11-12T10:00:00Z", "npy_0"),
                ("WTG-01", "2026-11-24T10:00:00Z", "npy_loose"),
                ("WTG-02", "2026-11-20T06:00:00Z", "npy_0"),
            ):
                ids[f"{asset} {at}"] = _post(client, base, keys["seed"], record_bytes[which], asset, at)
            deadline = time.monotonic() + 120
            while True:
                listed = client.get(
                    f"{base}/v1/diagnoses?limit=50", headers={"Authorization": f"Bearer {keys['seed']}"}
                ).json()
                if all(d["status"] == "done" for d in listed["items"]) or time.monotonic() > deadline:
                    break
                time.sleep(0.2)
            assert all(d["status"] == "done" for d in listed["items"]), listed
        yield {"base": base, "keys": keys, "ids": ids, "root": root}
    finally:
        server.close()


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    blocked: list[str] = []

    def guard(route):
        url = urlsplit(route.request.url)
        if url.scheme in ("data", "blob") or (url.hostname or "") in LOOPBACK:
            route.continue_()
        else:
            blocked.append(route.request.url)
            route.abort("blockedbyclient")

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=_chromium(),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport=VIEWPORT,
            accept_downloads=True,
            locale="en-GB",
            timezone_id="UTC",
        )
        context.set_default_timeout(TIMEOUT_MS)
        context.route("**/*", guard)
        context.add_init_script(INIT_SCRIPT)
        context.blocked = blocked
        try:
            yield context
        finally:
            context.close()
    assert not blocked, f"requests that would have left the host: {blocked}"


@pytest.fixture
def page(browser_context):
    """A new tab; after the test: no request left the host, no CSP violation, no uncaught script error."""
    tab = browser_context.new_page()
    errors: list[str] = []
    tab.on("pageerror", lambda exc: errors.append(str(exc)))
    yield tab
    violations = tab.evaluate("window.__csp || []") if not tab.is_closed() else []
    tab.close()
    assert not browser_context.blocked, f"requests that would have left the host: {browser_context.blocked}"
    assert not violations, f"Content-Security-Policy violations: {violations}"
    assert not errors, f"uncaught script errors: {errors}"


def sign_in(page, console, key: str = "engineer") -> None:
    page.goto(f"{console['base']}/console/")
    page.get_by_label("API key").fill(console["keys"][key])
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_selector("#fleet-table, .message")


def check_page(page, artifacts: Path, name: str) -> None:
    """Labels and contrast on the page as it stands, and its screenshot."""
    assert page.evaluate(UNLABELLED_JS) == [], "controls without a label"
    assert page.evaluate(CONTRAST_JS) == [], "text below 4.5:1 contrast"
    page.screenshot(path=str(artifacts / f"{name}.png"), full_page=True)


def tab_order(page, count: int, ready: str) -> list[str]:
    """The ids (or text) of the elements that Tab reaches from the top of the page, freshly loaded."""
    page.reload()
    page.locator(ready).first.wait_for()
    reached = []
    for _ in range(count):
        page.keyboard.press("Tab")
        now = page.evaluate(
            "(() => { const e = document.activeElement; return e.id || e.dataset.sort "
            "|| e.textContent.trim().slice(0, 40); })()"
        )
        if not reached or reached[-1] != now:  # a date input takes one Tab per part of the date
            reached.append(now)
    return reached


# ------------------------------------------------------------------ the tests, in the order an engineer goes
def test_sign_in_and_the_fleet(page, console, artifacts):
    page.goto(f"{console['base']}/console/")
    page.get_by_role("heading", name="Sign in").wait_for()
    check_page(page, artifacts, "sign-in")
    page.get_by_label("API key").fill("ps_not_a_key")
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#api-key-error")).to_contain_text("not valid")
    expect(page.locator("#api-key")).to_have_attribute("aria-invalid", "true")

    page.get_by_label("API key").fill(console["keys"]["engineer"])
    page.get_by_role("button", name="Sign in").click()
    table = page.locator("#fleet-table")
    table.wait_for()
    assets = table.locator("tbody tr").evaluate_all("rows => rows.map(r => r.dataset.asset)")
    assert assets == ["WTG-01", "WTG-02"], assets  # WTG-01 (alarm) first; WTG-09 is not this key's
    watch = table.locator("tr[data-asset='WTG-01']")
    assert watch.locator("td").nth(1).locator(".badge").inner_text() == "alarm"
    # its condition: no baseline yet (the asset learns one from eight records a class), so learning
    assert watch.locator("td.condition .badge").inner_text() == "learning"
    assert "%" in watch.locator("td").nth(2).inner_text()
    assert watch.locator("svg.sparkline circle").count() == 1
    assert page.locator("#who").inner_text().startswith("Key engineer")
    # the key is in this tab's sessionStorage and nowhere else
    assert page.evaluate("document.cookie") == ""
    assert page.evaluate("localStorage.length") == 0
    assert page.evaluate("sessionStorage.getItem('planetscope.api-key')") == console["keys"]["engineer"]
    check_page(page, artifacts, "fleet")

    page.get_by_label("State").select_option("normal")
    expect(table.locator("tbody tr")).to_have_count(1)
    assert table.locator("tbody tr").evaluate_all("rows => rows.map(r => r.dataset.asset)") == ["WTG-02"]
    page.get_by_label("State").select_option("")
    expect(table.locator("tbody tr")).to_have_count(2)
    # the service sorts: the header says the order at once, the rows follow its answer
    by_asset = page.locator("th:has(button[data-sort='asset'])")
    page.locator("button[data-sort='asset']").click()
    expect(by_asset).to_have_attribute("aria-sort", "ascending")
    page.locator("button[data-sort='asset']").click()
    expect(by_asset).to_have_attribute("aria-sort", "descending")
    expect(table.locator("tbody tr").first).to_have_attribute("data-asset", "WTG-02")
    assert "sort=-asset_id" in page.url
    page.locator("button[data-sort='asset']").click()
    expect(table.locator("tbody tr").first).to_have_attribute("data-asset", "WTG-01")
    assert table.locator("tbody tr").evaluate_all("rows => rows.map(r => r.dataset.asset)") == ["WTG-01", "WTG-02"]

    order = tab_order(page, 13, "#fleet-table")
    for wanted in (
        "Skip to content",
        "Fleet",
        "Upload",
        "Reference spectra",
        "Sign out",
        "state-filter",
        "asset-search",
        "asset",
        "condition",
        "state",
    ):
        assert wanted in order, (wanted, order)
    assert order.index("state-filter") < order.index("asset-search") < order.index("asset")

    # it refreshes itself
    page.goto(f"{console['base']}/console/?refresh_s=1")
    page.wait_for_function("() => Number(document.querySelector('.updated')?.dataset.refreshes) >= 3", timeout=10_000)


def test_upload_follows_the_job_to_the_diagnosis(page, console, artifacts, record_bytes, tmp_path):
    sign_in(page, console)
    page.goto(f"{console['base']}/console/upload")
    page.get_by_role("heading", name="Upload a record").wait_for()
    order = tab_order(page, 30, "#upload-submit")
    expected = [
        "record",
        "format",
        "channel",
        "units",
        "fs_hz",
        "asset_id",
        "measured_at",
        "speed_rpm",
        "power_kw",
        "power_uncertainty_kw",
        "preset",
        "overrides",
        "upload-submit",
    ]
    assert [o for o in order if o in expected] == expected, order

    # a csv whose only column is named like markup: the page must show the name, never run it
    record = tmp_path / "WTG-01 2026-12-05.csv"
    record.write_text(HOSTILE + "\n" + "\n".join(f"{v:.9e}" for v in record_bytes["samples_loose"]))
    page.set_input_files("#record", str(record))
    page.get_by_label("Asset").fill("WTG-01")
    page.get_by_label("Measured at (UTC)").fill("2026-12-05T09:30:00")
    page.get_by_label("Sampling rate [Hz]").fill("50")
    page.get_by_label("Carrier speed [rpm]").fill("12")
    page.get_by_label("Power [kW]").fill("2000")
    page.get_by_label("Power uncertainty [kW]").fill("80")
    page.get_by_label("Gearbox overrides (JSON)").fill("{not json")
    page.get_by_role("button", name="Diagnose").click()
    expect(page.locator("#overrides-error")).to_contain_text("not a JSON object")  # checked before sending
    page.get_by_label("Gearbox overrides (JSON)").fill("")
    page.get_by_role("button", name="Diagnose").click()
    expect(page.locator("#fs_hz-error")).to_contain_text("Hz", timeout=20_000)  # the service's 422, by loc
    expect(page.locator("#fs_hz")).to_have_attribute("aria-invalid", "true")
    assert page.locator("#asset_id-error").inner_text() == ""
    check_page(page, artifacts, "upload-errors")

    page.get_by_label("Sampling rate [Hz]").fill("5120")
    page.get_by_role("button", name="Diagnose").click()
    page.wait_for_url("**/console/diagnoses/dg_*", timeout=60_000)
    page.locator("#envelope-chart .chart-label").first.wait_for()
    assert page.locator("#record-channel").inner_text() == HOSTILE
    assert page.evaluate("window.__xss") is None
    assert page.locator("#record svg, #record img").count() == 0
    console["uploaded"] = page.url.rsplit("/", 1)[-1]
    uploaded = httpx.get(
        f"{console['base']}/v1/diagnoses/{console['uploaded']}",
        headers={"Authorization": f"Bearer {console['keys']['engineer']}"},
        timeout=30,
    ).json()
    assert uploaded["operating_point"]["power_uncertainty_kw"] == 80.0  # the form's, not the default
    console["uploaded_name"] = record.name


def test_diagnosis_envelope_lines_zoom_and_download(page, console, artifacts):
    sign_in(page, console)
    page.goto(f"{console['base']}/console/diagnoses/{console['uploaded']}")
    labels = page.locator("#envelope-chart .chart-label:not([hidden])")
    labels.first.wait_for()
    texts = labels.all_inner_texts()
    for wanted in ("1 f_c", "2 f_c", "3 f_c = 1 N f_c", "6 f_c = 2 N f_c", "10 f_c"):
        assert wanted in texts, texts
    status = page.locator("#envelope-chart .chart-status")
    expect(status).to_contain_text("Showing 0.00–2.50 Hz")  # 0 to 12.5 f_c at 12 rpm
    assert page.locator("#degree").inner_text().endswith("%")
    # the told speed, refined from the record's own lines within its prior
    assert (
        "refined" in page.locator("#speed-source").inner_text()
        and "told 12" in page.locator("#speed-source").inner_text()
    )
    assert page.locator("#quality .card-value").inner_text() == "good"
    assert "probability of looseness" in page.locator("#looseness").inner_text()
    assert page.locator(".evidence li").count() >= 3
    page.locator("#ratio-table").wait_for(state="attached")
    ratio_head = page.locator("#ratio-table thead th").all_text_contents()
    assert any("healthy template" in t for t in ratio_head) and any("best-fitting template" in t for t in ratio_head)

    def boxes(selector: str) -> list[dict]:
        return page.locator(selector).evaluate_all(
            "els => els.map(e => { const r = e.getBoundingClientRect(); "
            "return {t: e.textContent, l: r.left, r: r.right, top: r.top, b: r.bottom}; })"
        )

    def assert_apart(found: list[dict]) -> None:
        for i, a in enumerate(found):
            for b in found[i + 1 :]:
                overlap = a["l"] < b["r"] and b["l"] < a["r"] and a["top"] < b["b"] and b["top"] < a["b"]
                assert not overlap, f"labels {a['t']!r} and {b['t']!r} overlap"

    for chart in ("#envelope-chart", "#spectrum-chart"):
        assert_apart(boxes(f"{chart} .chart-label:not([hidden])"))
    check_page(page, artifacts, "diagnosis")

    # zoom: the toolbar, a drag across the plot, the keyboard; the labels stay apart at every step
    page.locator("#envelope-chart").get_by_role("button", name="Zoom in").click()
    expect(status).to_contain_text("Showing 0.625–1.875 Hz")
    page.locator("#envelope-chart").get_by_role("button", name="0–60 f_c").click()
    assert "unlabelled" in status.inner_text() or len(boxes("#envelope-chart .chart-label:not([hidden])")) > 0
    assert_apart(boxes("#envelope-chart .chart-label:not([hidden])"))
    # the mouse acts in the viewport: bring the plot into it first, as a user scrolls to it
    page.locator("#envelope-chart .u-over").scroll_into_view_if_needed()
    over = page.locator("#envelope-chart .u-over").bounding_box()
    at = page.evaluate(
        "([x, y]) => { const e = document.elementFromPoint(x, y); return e ? e.className : null; }",
        [over["x"] + over["width"] * 0.02, over["y"] + over["height"] / 2],
    )
    assert at == "u-over", f"the drag would start on {at!r}, not on the plot"
    page.mouse.move(over["x"] + over["width"] * 0.02, over["y"] + over["height"] / 2)
    page.mouse.down()
    page.mouse.move(over["x"] + over["width"] * 0.10, over["y"] + over["height"] / 2, steps=5)
    page.mouse.up()
    shown = status.inner_text()
    lo, hi = (float(x) for x in shown.split("Showing ")[1].split(" Hz")[0].split("–"))
    assert 0 < hi - lo < 1.5, shown
    assert_apart(boxes("#envelope-chart .chart-label:not([hidden])"))
    page.locator("#envelope-chart .chart-plot").focus()
    page.keyboard.press("0")
    expect(status).to_contain_text("Showing 0.00–2.50 Hz")
    page.keyboard.press("ArrowRight")
    expect(status).not_to_contain_text("Showing 0.00–2.50 Hz")
    page.keyboard.press("0")
    page.screenshot(path=str(artifacts / "diagnosis-viewport.png"))

    with page.expect_download() as info:
        page.get_by_role("button", name="Download the record").click()
    download = info.value
    assert download.suggested_filename == console["uploaded_name"]
    assert Path(download.path()).read_text().startswith(HOSTILE)


# what sticks out of the causes card: an element or a line of text past its border, or a box that scrolls sideways
CAUSES_OVERFLOW_JS = """
() => {
  const card = document.querySelector('#causes');
  const box = card.getBoundingClientRect();
  const [left, right] = [box.left + card.clientLeft, box.left + card.clientLeft + card.clientWidth];
  const name = (n) => (n.nodeType === 3 ? `text "${n.textContent.trim().slice(0, 40)}"`
    : `${n.tagName}.${n.className}`);
  const bad = [];
  for (const el of [card, ...card.querySelectorAll('*')]) {
    if (el.clientWidth > 0 && el.scrollWidth > el.clientWidth + 1) {
      bad.push(`${name(el)} scrolls: ${el.scrollWidth} > ${el.clientWidth} px`);
    }
  }
  const walker = document.createTreeWalker(card, NodeFilter.SHOW_ELEMENT | NodeFilter.SHOW_TEXT);
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    let rects;
    if (n.nodeType === 3) {
      const range = document.createRange();
      range.selectNodeContents(n);
      rects = [...range.getClientRects()];
    } else {
      rects = [n.getBoundingClientRect()];
    }
    for (const r of rects) {
      if (r.width > 0 && (r.left < left - 0.5 || r.right > right + 0.5)) {
        bad.push(`${name(n)} spans ${r.left.toFixed(0)}–${r.right.toFixed(0)} px, `
                 + `the card ${left.toFixed(0)}–${right.toFixed(0)}`);
      }
    }
  }
  return bad;
}
"""

# each cause's row: its label and the text of the row
CAUSE_ROWS_JS = """
() => Object.fromEntries([...document.querySelectorAll('#causes li')]
  .map((li) => [li.querySelector('label').textContent.trim().replace(/ /g, '_'), li.textContent]))
"""

# a cause a later model might add, with keys the console does not know: read as "key: value", never as JSON
FUTURE_CAUSE = {
    "cause": "sun_gear_crack",
    "probability": 0.0123,
    "parameter": {
        "crack_depth_mm": 1.23456,
        "planets": [1, 3],
        "tooth_interval": [0.123456, 0.987654],
        "a_rather_long_identifier_without_any_blank": "x" * 160,
        "fit": {"chi2": 3.14159, "dof": 7, "beyond": True},
    },
}


#: a load-sharing reading at a quarter of rated torque (docs/model.md Eq. 117): K_γ 1.31 there, 1.08 at rated
QUARTER_TORQUE_LOAD_SHARING = {
    "k_gamma": 1.31,
    "k_gamma_interval": [1.15, 1.54],
    "torque_ratio": 0.25,
    "k_gamma_at_rated_torque": 1.08,
    "k_gamma_at_rated_torque_interval": [1.04, 1.15],
    "load_asymmetry_at_rated_torque": 0.16,
    "load_asymmetry_at_rated_torque_interval": [0.11, 0.22],
}


def test_diagnosis_causes_read_as_an_engineer_reads_them(page, console, artifacts):
    """Each cause's estimate in words and rounded numbers (K_γ, the 1P ripple in %, the degree with its 90 %
    interval), never JSON, and wrapped inside the card at a wide and a narrow window; a future cause's
    unknown keys too."""
    diagnosis = console["ids"]["WTG-01 2026-11-24T10:00:00Z"]  # the 60 % loose record
    doc = httpx.get(
        f"{console['base']}/v1/diagnoses/{diagnosis}",
        headers={"Authorization": f"Bearer {console['keys']['engineer']}"},
        timeout=30,
    ).json()
    causes = {c["cause"]: c["parameter"] for c in doc["severity"]["causes"]}
    assert {"looseness", "load_sharing", "torque_ripple", "healthy"} <= set(causes), causes
    sign_in(page, console)
    page.goto(f"{console['base']}/console/diagnoses/{diagnosis}")
    page.locator("#causes li").first.wait_for()
    rows = page.evaluate(CAUSE_ROWS_JS)
    assert set(rows) == set(causes), rows

    loose = causes["looseness"]
    lo, hi = loose["interval_percent"]
    assert f"degree {loose['degree_percent']:.1f} %" in rows["looseness"], rows["looseness"]
    assert f"90 % interval {lo:.1f}–{hi:.1f} %" in rows["looseness"], rows["looseness"]
    assert {"1": "one planet loose", "2": "two planets loose", "all": "every planet loose"}[
        loose["loose_planets"]
    ] in rows["looseness"], rows["looseness"]
    share = causes["load_sharing"]
    k_lo, k_hi = share["k_gamma_interval"]
    assert f"K_γ {share['k_gamma']:.3f} (90 % interval {k_lo:.3f}–{k_hi:.3f})" in rows["load_sharing"], rows
    assert f"at {100 * share['torque_ratio']:.0f} % of rated torque" in rows["load_sharing"], rows
    ripple = causes["torque_ripple"]
    assert f"1P ripple {ripple['ripple_1p_percent']:.1f} % of the mean torque" in rows["torque_ripple"], rows
    assert "the planets pass the sensor alike" in rows["healthy"], rows["healthy"]
    if "unexplained" in rows:
        assert "best fit" in rows["unexplained"] or "none of the modelled causes" in rows["unexplained"], rows
    card = page.locator("#causes").inner_text()
    for mark in ("{", "}", '"', "parameter"):
        assert mark not in card, f"{mark!r} in the causes card: {card}"
    assert page.evaluate(CAUSES_OVERFLOW_JS) == []
    check_page(page, artifacts, "diagnosis-causes")

    # a future cause, through the same page: its keys in words, its numbers rounded, its long word wrapped; and
    # the load sharing read at a quarter of rated torque, which says what the same errors make at rated torque
    def with_future_cause(route):
        answer = route.fetch()
        body = answer.json()
        body["severity"]["causes"].append(FUTURE_CAUSE)
        for cause in body["severity"]["causes"]:
            if cause["cause"] == "load_sharing":
                cause["parameter"].update(QUARTER_TORQUE_LOAD_SHARING)
        route.fulfill(response=answer, json=body)

    page.route(f"**/v1/diagnoses/{diagnosis}", with_future_cause)
    for width in (VIEWPORT["width"], 560):
        page.set_viewport_size({"width": width, "height": VIEWPORT["height"]})
        page.reload()
        page.locator("#causes li").nth(len(causes)).wait_for()
        future = page.evaluate(CAUSE_ROWS_JS)["sun_gear_crack"]
        for wanted in ("crack depth: 1.23\xa0mm", "at planets 1 and 3", "tooth interval: 0.123–0.988", "chi2: 3.14"):
            assert wanted in future, future
        share = page.evaluate(CAUSE_ROWS_JS)["load_sharing"]
        assert "at 25 % of rated torque" in share and "K_γ 1.080 at rated torque (1.040–1.150)" in share, share
        card = page.locator("#causes").inner_text()
        assert "{" not in card and "}" not in card and '"' not in card, card
        assert page.evaluate(CAUSES_OVERFLOW_JS) == [], f"at {width} px"
        page.locator("#causes").screenshot(path=str(artifacts / f"diagnosis-causes-{width}.png"))
    page.unroute(f"**/v1/diagnoses/{diagnosis}")
    page.set_viewport_size(VIEWPORT)


def test_asset_page(page, console, artifacts):
    sign_in(page, console)
    page.goto(f"{console['base']}/console/assets/WTG-01")
    rows = page.locator("#diagnoses-table tbody tr")
    expect(rows).to_have_count(4)
    assert page.locator("#trend .chart").count() == 2
    assert page.locator("#baseline").count() == 0  # the service has no baseline for it: nothing
    # no baseline, so the condition is learning, and the card says what it needs and the rule
    condition = page.locator("#condition")
    expect(condition.locator(".badge")).to_have_text("learning")
    expect(condition).to_contain_text("No baseline yet: set one from 5 healthy records per operating class.")
    expect(condition).to_contain_text("reaches 0.5")
    check_page(page, artifacts, "asset")


def test_asset_events_are_recorded_and_listed(page, console, artifacts):
    """The engineer records a replaced bearing on the asset page: a time in the future is refused next to its
    field (the service's 422 names ``at``), a right one appears in the events table, newest first."""
    sign_in(page, console, "engineer")
    page.goto(f"{console['base']}/console/assets/WTG-01")
    form = page.locator("#event-form")
    expect(form).to_be_visible()
    expect(page.locator("#events p.muted")).to_have_text("No events recorded.")
    form.get_by_label("Event").select_option("bearing_replaced")
    form.get_by_label("At (UTC)").fill("2999-01-01T08:00:00")
    form.get_by_role("button", name="Record the event").click()
    expect(page.locator("#event-at-error")).to_contain_text("in the future")
    expect(page.locator("#events-table tbody tr")).to_have_count(0)
    form.get_by_label("At (UTC)").fill("2026-11-03T08:00:00")
    form.get_by_label("Note").fill("planet 2 bearing, work order 4471")
    form.get_by_role("button", name="Record the event").click()
    rows = page.locator("#events-table tbody tr")
    expect(rows).to_have_count(1)
    expect(rows.first).to_contain_text("Bearing replaced")
    expect(rows.first).to_contain_text("work order 4471")
    expect(page.locator("#event-at-error")).to_have_text("")
    check_page(page, artifacts, "asset-events")


def test_an_operator_subscribes_a_webhook_and_sees_its_secret_once(page, console, artifacts):
    """Only an admin key has the Webhooks page. A loopback receiver is refused next to its URL (this service
    allows no inside network); a public one is subscribed, its secret shown once, and listed without it."""
    sign_in(page, console, "engineer")
    expect(page.locator("#nav")).not_to_contain_text("Webhooks")
    page.get_by_role("button", name="Sign out").click()
    sign_in(page, console, "operator")
    page.locator("#nav").get_by_role("link", name="Webhooks").click()
    page.get_by_role("heading", name="Webhooks", exact=True).wait_for()
    expect(page.locator("#webhooks-empty")).to_be_visible()
    form = page.locator("#webhook-form")
    form.get_by_label("URL").fill("http://127.0.0.1:9/hook")
    form.get_by_role("button", name="Subscribe").click()
    expect(page.locator("#webhook-url-error")).to_contain_text("loopback")
    form.get_by_label("URL").fill("https://93.184.216.34/hooks/planetscope")
    form.get_by_label("An asset went silent").check()
    form.get_by_label("Assets").fill("WTG-0*")
    form.get_by_label("Least state").select_option("watch")
    form.get_by_role("button", name="Subscribe").click()
    expect(page.locator("#webhook-secret")).to_contain_text("whsec_")
    rows = page.locator("#webhooks-table tbody tr")
    expect(rows).to_have_count(1)
    expect(rows.first).to_contain_text("asset.state_changed, asset.silent")
    expect(rows.first).to_contain_text("WTG-0*")
    expect(page.locator("#webhook-url-error")).to_have_text("")
    check_page(page, artifacts, "webhooks")
    page.reload()
    page.locator("#webhooks-table").wait_for()
    assert page.locator("#webhook-secret").count() == 0  # shown once
    page.on("dialog", lambda dialog: dialog.accept())
    rows.first.get_by_role("button", name="Remove").click()
    expect(page.locator("#webhooks-empty")).to_be_visible()


def test_reference_spectra_side_by_side(page, console, artifacts):
    sign_in(page, console)
    page.goto(f"{console['base']}/console/reference")
    for key in ("a", "b"):
        page.locator(f"#{key}-duration_s").fill("10")
    page.get_by_role("button", name="Simulate both").click()
    for key in ("a", "b"):
        page.locator(f"#{key}-kinematics").wait_for(timeout=90_000)
        page.locator(f"#{key}-envelope-chart .chart-label").first.wait_for()
    carrier = page.locator("#a-kinematics tr", has_text="carrier f_c").locator("td").first.inner_text()
    assert carrier == "0.2000"
    a_status = page.locator("#a-envelope-chart .chart-status")
    b_status = page.locator("#b-envelope-chart .chart-status")
    page.locator("#a-envelope-chart").get_by_role("button", name="Zoom in").click()
    expect(a_status).to_contain_text("Showing 0.625–1.875 Hz")
    expect(b_status).to_contain_text("Showing 0.625–1.875 Hz")  # the columns move together
    check_page(page, artifacts, "reference")
    with page.expect_download() as info:
        page.locator("#a-results").get_by_role("button", name="Download csv").click()
    assert info.value.suggested_filename.endswith(".csv")


def test_another_keys_asset_is_a_403_page(page, console, artifacts):
    sign_in(page, console)
    page.goto(f"{console['base']}/console/assets/WTG-09")
    page.get_by_role("heading", name="Not permitted").wait_for()
    assert "HTTP 403" in page.locator(".problem-page").inner_text()
    assert "WTG-09" in page.locator(".problem-page").inner_text()
    check_page(page, artifacts, "forbidden")
    page.goto(f"{console['base']}/console/diagnoses/{console['ids']['WTG-09']}")
    page.get_by_role("heading", name="Not permitted").wait_for()
    page.goto(f"{console['base']}/console/no-such-page")
    page.get_by_role("heading", name="Not found").wait_for()


def test_sign_out_forgets_the_key(page, console):
    sign_in(page, console)
    page.get_by_role("button", name="Sign out").click()
    page.get_by_role("heading", name="Sign in").wait_for()
    page.wait_for_function("() => sessionStorage.length === 0")


def test_an_open_service_asks_for_no_key(browser_context, tmp_path, warm_data_dir, artifacts):
    """No keys file (loopback only): the console opens on the fleet, and says the service is open."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
    env.update(
        {
            "PLANETSCOPE_DATA_DIR": str(tmp_path / "data"),
            "PLANETSCOPE_WORKERS": "1",
            "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": os.pathsep.join([str(PROJECT_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        }
    )
    server = Server(env, tmp_path / "serve-open.log")
    tab = browser_context.new_page()
    try:
        with httpx.Client(timeout=30) as client:
            server.wait_ready(client)
        tab.goto(f"{server.base_url}/")
        tab.get_by_role("heading", name="Fleet").wait_for()
        assert tab.get_by_role("heading", name="Sign in").count() == 0
        expect(tab.locator("#who")).to_contain_text("open service")
        expect(tab.locator("main")).to_contain_text("No diagnoses yet")
        tab.screenshot(path=str(artifacts / "open-fleet.png"))
        assert tab.evaluate("window.__csp") == []
    finally:
        tab.close()
        server.close()
    assert not browser_context.blocked


def test_a_fleet_of_10000_assets_opens_with_its_alarm_on_top_in_a_few_requests(browser_context, tmp_path, artifacts):
    """Issue #26 item 1: with 3 012 assets, one in alarm, the fleet page showed 2000 rows, "2000 assets: 2000
    normal" and no alarm under the alarm filter, after two requests per asset (4 022 on one load, 1 953 of them
    429 from the key's own rate). 10 000 assets here, seeded in the database, one in alarm, and a key whose rate
    is 12 requests at once and 1 a second: the page opens on the alarm with the fleet's counts, the alarm filter
    and the next page are one query each with the page's sparklines, and no answer is a 429. The load time is
    measured by benchmarks/fleet_console.py, not here."""
    from tests.support.fleet import big_fleet, fleet_server

    alarm = "WTG-07321"
    # a burst of 12 holds the test's 11 requests however fast the machine clicks through the five views (with
    # 10, a quiet machine made the eleventh within the first second: a 429); the regression made thousands
    with fleet_server(tmp_path, big_fleet(10_000, alarm_at=7321), rate_per_minute=60, rate_burst=12) as fleet:
        tab = browser_context.new_page()
        calls: list[str] = []
        statuses: list[int] = []
        errors: list[str] = []
        tab.on("request", lambda r: calls.append(urlsplit(r.url).path) if "/v1/" in r.url else None)
        tab.on("response", lambda r: statuses.append(r.status) if "/v1/" in r.url else None)
        tab.on("pageerror", lambda exc: errors.append(str(exc)))
        try:
            tab.goto(f"{fleet['base']}/console/?refresh_s=3600")
            tab.get_by_label("API key").fill(fleet["key"])
            calls.clear()  # the page's first question, without a key: /v1/session, 401
            statuses.clear()
            started = time.monotonic()
            tab.get_by_role("button", name="Sign in").click()
            rows = tab.locator("#fleet-table tbody tr")
            expect(rows.first).to_have_attribute("data-asset", alarm, timeout=TIMEOUT_MS)  # a busy CI machine
            loaded = time.monotonic() - started
            expect(rows).to_have_count(100)
            assert rows.first.locator("td").nth(1).locator(".badge").inner_text() == "alarm"
            assert rows.first.locator("svg.sparkline circle").count() == 1
            assert "62.0 %" in rows.first.locator("td").nth(2).inner_text()
            expect(tab.locator(".summary")).to_have_text("10,000 assets: 1 alarm, 9,999 normal")
            expect(tab.locator(".pager-position")).to_have_text("1–100 of 10,000")
            # the sign-in's session, then the fleet's page and its sparklines
            assert calls == ["/v1/session", "/v1/assets", "/v1/assets/trends"], calls
            print(f"\n10 000 assets: the alarm on top {loaded:.2f} s after Sign in (not a timed test)")
            check_page(tab, artifacts, "fleet-10000")

            tab.get_by_label("State").select_option("alarm")
            expect(rows).to_have_count(1)
            expect(tab.locator(".summary")).to_have_text("10,000 assets: 1 alarm, 9,999 normal (1 shown)")
            assert tab.locator("#page-next").is_hidden()
            tab.get_by_label("State").select_option("")
            expect(rows).to_have_count(100)
            tab.get_by_role("button", name="Next page").click()
            expect(tab.locator(".pager-position")).to_have_text("101–200 of 10,000")
            assert rows.first.get_attribute("data-asset") != alarm
            assert tab.get_by_role("button", name="Previous page").is_enabled()
            tab.get_by_label("Asset").fill("wtg-0732")
            expect(rows).to_have_count(10)
            expect(rows.first).to_have_attribute("data-asset", alarm)
            assert "asset_prefix=wtg-0732" in tab.url
            # five views of the fleet (the first, the alarm filter, every state again, the next page, a prefix
            # typed), each one page and its sparklines
            assert calls == ["/v1/session", *["/v1/assets", "/v1/assets/trends"] * 5], calls
            assert 429 not in statuses and all(s == 200 for s in statuses), statuses
            assert tab.evaluate("window.__csp") == [] and errors == []
        finally:
            tab.close()
