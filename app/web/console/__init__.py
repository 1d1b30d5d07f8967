"""The engineers' web console: pages under ``/console``, their static files, and the headers that guard them.

Every page is the same HTML shell (``static/index.html``); its scripts read the
path and draw the page from the ``/v1`` API. Everything the pages load —
scripts, styles, fonts, the chart library — is served from ``static/`` by the
service itself (third-party files and their versions: ``static/vendor/VENDOR.md``).

Access: the page asks for an API key once and keeps it in the tab's
``sessionStorage``; the scripts send it as ``Authorization: Bearer``. No cookie
is ever set, so a page of another site cannot make the browser send an
authenticated request (no CSRF by construction), and the key is gone when the
tab closes. In an open service (no keys, loopback only) nothing is asked.

Every answer under ``/console`` (and the ``/`` redirect) carries a strict
Content-Security-Policy (scripts, styles, fonts and connections from this
origin only; no inline script or style; no framing), ``nosniff`` and
``no-referrer``. The scripts insert every value from a record or a key with
DOM APIs and ``textContent``, never as HTML.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

STATIC_DIR = Path(__file__).resolve().parent / "static"
PREFIX = "/console"

CONTENT_SECURITY_POLICY = "; ".join(
    (
        "default-src 'none'",
        "script-src 'self'",
        "style-src 'self'",
        "img-src 'self' data: blob:",
        "font-src 'self'",
        "connect-src 'self'",
        "form-action 'self'",
        "base-uri 'none'",
        "frame-ancestors 'none'",
    )
)

SECURITY_HEADERS: tuple[tuple[bytes, bytes], ...] = tuple(
    (k.encode(), v.encode())
    for k, v in (
        ("Content-Security-Policy", CONTENT_SECURITY_POLICY),
        ("X-Content-Type-Options", "nosniff"),
        ("Referrer-Policy", "no-referrer"),
        ("X-Frame-Options", "DENY"),
        ("Cross-Origin-Opener-Policy", "same-origin"),
        ("Cross-Origin-Resource-Policy", "same-origin"),
        ("Permissions-Policy", "camera=(), microphone=(), geolocation=(), payment=(), usb=()"),
    )
)

router = APIRouter(prefix=PREFIX, include_in_schema=False)


def _shell() -> str:
    return (STATIC_DIR / "index.html").read_text(encoding="utf-8")


def _page(status: int = 200) -> HTMLResponse:
    # revalidated on every load, so a new release's scripts are never mixed with an old shell
    return HTMLResponse(_shell(), status_code=status, headers={"Cache-Control": "no-cache"})


@router.get("")
@router.get("/")
@router.get("/upload")
@router.get("/reference")
@router.get("/webhooks")
@router.get("/assets/{asset_id}")
@router.get("/diagnoses/{diagnosis_id}")
def page() -> HTMLResponse:
    return _page()


#: The console's pages below ``/console/`` (the routes of :func:`page`), to redirect a bookmark with a slash.
_PAGES = re.compile(r"(upload|reference|webhooks|assets/[^/]+|diagnoses/[^/]+)")


@router.get("/{rest:path}")
def unknown_page(rest: str, request: Request) -> Response:
    """The shell with 404: its scripts say that there is no such page and link to the fleet. A page's path with
    trailing slashes (a bookmark of ``/console/upload/``) is a 308 to the page, its ``Location`` the path alone
    (never built from the Host header)."""
    bare = rest.rstrip("/")
    if bare != rest and _PAGES.fullmatch(bare):
        query = request.url.query
        return RedirectResponse(f"{PREFIX}/{bare}" + (f"?{query}" if query else ""), status_code=308)
    return _page(404)


class ConsoleHeaders:
    """Pure ASGI: the security headers on every answer under ``/console`` and on ``/``."""

    def __init__(self, app: Any):
        self.app = app

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        path = scope.get("path", "") if scope["type"] == "http" else ""
        if not (path == "/" or path == PREFIX or path.startswith(PREFIX + "/")):
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                names = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in SECURITY_HEADERS if k.lower() not in names]
                if b"cache-control" not in names:
                    extra.append((b"Cache-Control", b"no-cache"))
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        await self.app(scope, receive, send_with_headers)


def install(app: FastAPI) -> None:
    """Mount the console on ``app``: ``/`` redirects to it, ``/console/static`` serves its files."""

    @app.get("/", include_in_schema=False)
    def root() -> RedirectResponse:
        return RedirectResponse(f"{PREFIX}/", status_code=302)

    # the static mount first: the pages' catch-all must not shadow it
    app.mount(f"{PREFIX}/static", StaticFiles(directory=STATIC_DIR), name="console-static")
    app.include_router(router)
    app.add_middleware(ConsoleHeaders)
