"""uvicorn's h11 protocol with the guards it lacks: a deadline for a request's headers, a connection limit
that sheds slow-header connections first, and problem documents for the answers uvicorn writes itself.

uvicorn has no timeout on receiving a request: ``timeout_keep_alive`` covers the idle time between requests
and is disarmed by every byte received, so a client that sends a header line every 10 s (or half a request,
then nothing) holds its connection for ever, and 50 of them fill ``--limit-concurrency`` (uvicorn's issue
#157 lists the missing timeouts; ASGI middleware cannot help, it runs once the headers are parsed). Here:

- **header deadline:** from the connection's start, and again after each response, the next request's
  headers must be complete within ``PLANETSCOPE_HEADER_TIMEOUT_S`` (10 s), however they trickle; past it
  the connection gets a 408 problem document and is closed (an idle keep-alive connection that sent
  nothing is just closed, as uvicorn does after its 5 s);
- **connection limit:** at ``PLANETSCOPE_MAX_CONNECTIONS`` a new connection first evicts the connection
  that has waited longest for its headers (over a second: a slow client, not one mid-request), else gets a
  503 problem document with ``Retry-After``;
- **uvicorn's own answers** as RFC 9457 problem documents: an invalid request 400, headers beyond h11's
  buffer (a 1 MB ``Authorization``) 431, the 503 above.

The body's pace is :class:`app.web.middleware.AccessMiddleware`'s (``PLANETSCOPE_BODY_IDLE_TIMEOUT_S``, 408).
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

import h11
from h11._connection import DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
from uvicorn.protocols.http.h11_impl import H11Protocol

log = logging.getLogger("planetscope.http")

#: a connection waiting for its headers this long may be evicted for a new one when the limit is reached [s]
EVICTABLE_AFTER_S = 1.0
#: how long a connection refused for its headers keeps reading (and dropping) before it closes [s]
LINGER_S = 1.0


def problem_bytes(status: int, reason: str, slug: str, detail: str, extra: dict[str, str] | None = None) -> bytes:
    """A whole HTTP/1.1 answer carrying a problem document, closing the connection."""
    body = json.dumps({"type": f"/problems/{slug}", "title": reason, "status": status, "detail": detail}).encode()
    headers = {
        "content-type": "application/problem+json",
        "content-length": str(len(body)),
        "connection": "close",
        **(extra or {}),
    }
    head = f"HTTP/1.1 {status} {reason}\r\n" + "".join(f"{k}: {v}\r\n" for k, v in headers.items()) + "\r\n"
    return head.encode("latin-1") + body


def guarded_protocol(header_timeout_s: float, max_connections: int) -> type:
    """The protocol class for ``uvicorn.run(http=...)`` with these limits."""

    class GuardedH11Protocol(H11Protocol):
        def connection_made(self, transport: Any) -> None:
            super().connection_made(transport)
            self._header_timer: Any = None
            self._waiting_since: float | None = None
            self._received_any = False
            if len(self.connections) > max_connections and not self._evict_one():
                self.connections.discard(self)
                log.warning("connection refused: at the connection limit", extra={"limit": max_connections})
                transport.write(
                    problem_bytes(
                        503,
                        "Service Unavailable",
                        "unavailable",
                        f"the service is at its limit of {max_connections} open connections "
                        "(PLANETSCOPE_MAX_CONNECTIONS); retry shortly",
                        {"retry-after": "1"},
                    )
                )
                transport.close()
                return
            self._arm()

        # -- the header deadline
        def _arm(self) -> None:
            self._disarm()
            self._waiting_since = time.monotonic()
            self._received_any = False
            self._header_timer = self.loop.call_later(header_timeout_s, self._header_timeout)

        def _disarm(self) -> None:
            timer = getattr(self, "_header_timer", None)
            if timer is not None:
                timer.cancel()
            self._header_timer = None
            self._waiting_since = None

        def _awaiting_headers(self) -> bool:
            return self.conn.their_state is h11.IDLE and (self.cycle is None or self.cycle.response_complete)

        def _header_timeout(self) -> None:
            self._header_timer = None
            if self.transport.is_closing() or not self._awaiting_headers():
                return
            self._shed(
                f"the request's headers did not arrive within {header_timeout_s:g} s "
                "(PLANETSCOPE_HEADER_TIMEOUT_S); send them at once"
            )

        def _shed(self, detail: str) -> None:
            self._disarm()
            if self._received_any:
                self.transport.write(problem_bytes(408, "Request Timeout", "request-timeout", detail))
            self.transport.close()

        def _evict_one(self) -> bool:
            now = time.monotonic()
            peers: set[Any] = self.connections  # uvicorn types them as any protocol; here each is this class
            candidates = [
                c
                for c in peers
                if c is not self
                and getattr(c, "_waiting_since", None)
                and now - c._waiting_since > EVICTABLE_AFTER_S
                and c._awaiting_headers()
            ]
            if not candidates:
                return False
            oldest = min(candidates, key=lambda c: c._waiting_since)
            oldest._shed("a new connection took this one's place: its headers were too slow")
            oldest.connections.discard(oldest)
            return True

        def data_received(self, data: bytes) -> None:
            if getattr(self, "_draining", False):
                return  # a lingering close: what the client still sends is dropped
            if data:
                self._received_any = True
            super().data_received(data)
            if self._header_timer is not None and not self._awaiting_headers():
                self._disarm()  # the headers are in: the body has its own idle timeout

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if not self.transport.is_closing():
                self._arm()

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

        # -- uvicorn's own answers as problem documents
        def send_400_response(self, msg: str) -> None:
            buffered = len(self.conn.trailing_data[0]) if hasattr(self.conn, "trailing_data") else 0
            limit = getattr(self.config, "h11_max_incomplete_event_size", None) or DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
            if buffered >= limit:
                answer = problem_bytes(
                    431,
                    "Request Header Fields Too Large",
                    "invalid-request",
                    f"the request line and headers are over {limit} bytes; send shorter headers "
                    "(an API key is 46 characters)",
                )
            else:
                answer = problem_bytes(400, "Bad Request", "invalid-request", "the request is not valid HTTP/1.1")
            self._disarm()
            self.transport.write(answer)
            # close after a moment, reading and dropping the rest meanwhile: closing with unread data would
            # reset the connection, and the client would never read the answer
            self._draining = True
            self.loop.call_later(LINGER_S, self.transport.close)

    return GuardedH11Protocol
