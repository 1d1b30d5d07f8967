"""Resource limits on a real server: a trickled body is cut off, slow clients do not hold up others,
an oversized upload is refused before it is read, and memory stays bounded."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import httpx
import pytest

from tests.support import PROJECT_ROOT as ROOT
from tests.support.process import Server

#: the connection limit and header deadline of the shared server (the slow-header test fills the limit)
MAX_CONNECTIONS = 30
HEADER_TIMEOUT_S = 2.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("limits")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
    env.update(
        {
            "PLANETSCOPE_DATA_DIR": str(tmp_path / "data"),
            "PLANETSCOPE_WORKERS": "1",
            "PLANETSCOPE_BODY_IDLE_TIMEOUT_S": "1",
            "PLANETSCOPE_MAX_UPLOAD_MB": "4",
            "PYTHONUNBUFFERED": "1",
            "PLANETSCOPE_MAX_CONNECTIONS": str(MAX_CONNECTIONS),
            "PLANETSCOPE_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
            "PYTHONPATH": str(ROOT),
        }
    )
    srv = Server(env, tmp_path / "serve.log")
    try:
        with httpx.Client() as client:
            srv.wait_ready(client)
        yield srv
    finally:
        srv.close()


def _slow_upload(port: int, length: int) -> socket.socket:
    """Open a connection, send the headers of a multipart upload of ``length`` bytes and a first bit of it."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall(
        b"POST /v1/diagnoses HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: multipart/form-data; boundary=b\r\n"
        + f"Content-Length: {length}\r\n\r\n".encode()
        + b"--b\r\n"
    )
    return s


def _answer(s: socket.socket) -> bytes:
    chunks = []
    while True:
        try:
            chunk = s.recv(65536)
        except (TimeoutError, ConnectionResetError):
            break
        if not chunk:
            break
        chunks.append(chunk)
        if b"\r\n\r\n" in b"".join(chunks) and b"}" in chunk:
            break
    return b"".join(chunks)


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_a_trickled_body_is_cut_off_and_others_are_served(server):
    slow = [_slow_upload(server.port, 1_000_000) for _ in range(20)]
    try:
        # while twenty clients hold their uploads open, others are answered at once
        with httpx.Client(base_url=server.base_url) as client:
            for _ in range(10):
                started = time.monotonic()
                assert client.get("/healthz").status_code == 200
                assert time.monotonic() - started < 0.5
            assert client.get("/v1/gearboxes/presets").status_code == 200
        # after the idle timeout (1 s here) each slow upload gets a 408 problem and is closed
        time.sleep(1.5)
        answers = [_answer(s) for s in slow]
        assert all(a.startswith(b"HTTP/1.1 408") for a in answers), answers[0][:300]
        assert b"application/problem+json" in answers[0] and b"PLANETSCOPE_BODY_IDLE_TIMEOUT_S" in answers[0]
    finally:
        for s in slow:
            s.close()


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_an_oversized_upload_is_refused_before_it_is_read(server):
    rss_before = _rss_kib(server.proc.pid)
    s = _slow_upload(server.port, 2 * 2**30)  # claims 2 GiB against the 4 MiB limit
    try:
        answer = _answer(s)
    finally:
        s.close()
    assert answer.startswith(b"HTTP/1.1 413"), answer[:300]
    # and one that claims nothing but streams past the limit is cut off as it arrives
    with httpx.Client(base_url=server.base_url, timeout=30) as client:

        def body():
            yield b'--b\r\nContent-Disposition: form-data; name="record"; filename="r.f32le"\r\n\r\n'
            for _ in range(64):
                yield b"\0" * 2**20

        big = client.post("/v1/diagnoses", content=body(), headers={"content-type": "multipart/form-data; boundary=b"})
        assert big.status_code == 413
    # the server did not hold the 64 MiB it was sent (allow 40 MiB of noise for allocator and caches)
    assert _rss_kib(server.proc.pid) - rss_before < 40 * 1024


def _trickle_headers(port: int) -> socket.socket:
    """A connection that sends half a request line and then nothing (a header slowloris)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
    return s


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_slow_headers_are_cut_off_and_overload_is_a_problem_document(server):
    """A header line every 10 s held a connection for 60 s, and 50 such sockets at PLANETSCOPE_MAX_CONNECTIONS=50
    gave every other client a plain-text 503: the headers now have a deadline (408), a new client takes the place
    of the slowest-header connection, and what is still refused is a problem document."""
    slow = [_trickle_headers(server.port) for _ in range(MAX_CONNECTIONS + 5)]
    try:
        time.sleep(1.2)  # the slow ones have waited past the eviction threshold
        with httpx.Client(base_url=server.base_url, timeout=10) as client:
            for _ in range(5):
                answer = client.get("/healthz")
                assert answer.status_code == 200, answer.text  # served: a slow-header connection made room
        answers = [_answer(s) for s in slow]
        refused = [a for a in answers if a.startswith(b"HTTP/1.1 503")]
        timed_out = [a for a in answers if a.startswith(b"HTTP/1.1 408")]
        assert refused and timed_out and len(refused) + len(timed_out) == len(answers), [a[:40] for a in answers]
        for answer in (refused[0], timed_out[0]):
            assert b"application/problem+json" in answer and b'"status":' in answer
        assert b"PLANETSCOPE_HEADER_TIMEOUT_S" in timed_out[-1]
    finally:
        for s in slow:
            s.close()


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_uvicorns_own_answers_are_problem_documents(server):
    s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    try:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer " + b"k" * 2**20 + b"\r\n\r\n")
        answer = _answer(s)
    finally:
        s.close()
    assert answer.startswith(b"HTTP/1.1 431") and b"application/problem+json" in answer, answer[:300]
    s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    try:
        s.sendall(b"NOT HTTP AT ALL\r\n\r\n")
        answer = _answer(s)
    finally:
        s.close()
    assert answer.startswith(b"HTTP/1.1 400") and b"application/problem+json" in answer, answer[:300]
    with httpx.Client(base_url=server.base_url, timeout=10) as client:
        assert client.head("/healthz").status_code == 200
        assert client.options("/healthz").status_code == 204
