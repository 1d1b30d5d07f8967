"""An S3 server on loopback for the test session: moto's server mode in its own process.

``s3_server`` (session fixture) starts ``python -m moto.server -H 127.0.0.1 -p <free port>`` and yields an
:class:`S3Server` with its endpoint URL and the ``AWS_*`` environment a client (or a service process) needs;
``s3_bucket`` (function) makes a new, empty bucket on it and yields its ``s3://bucket/prefix`` URL with the
environment set for the test. moto keeps everything in the server's memory; it is stopped at the session's
end, even when a test failed.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

from tests.support.service import free_port

#: moto accepts any credentials; these only have to be present for boto3
CREDENTIALS = {
    "AWS_ACCESS_KEY_ID": "planetscope-test",
    "AWS_SECRET_ACCESS_KEY": "planetscope-test-secret",
    "AWS_DEFAULT_REGION": "us-east-1",
}


@dataclass
class S3Server:
    endpoint_url: str
    proc: subprocess.Popen

    @property
    def env(self) -> dict[str, str]:
        """The variables of a client of this server (credentials, region, endpoint)."""
        return {**CREDENTIALS, "AWS_ENDPOINT_URL": self.endpoint_url, "PLANETSCOPE_S3_ENDPOINT_URL": self.endpoint_url}

    def client(self):
        import boto3

        return boto3.client(
            "s3",
            endpoint_url=self.endpoint_url,
            aws_access_key_id=CREDENTIALS["AWS_ACCESS_KEY_ID"],
            aws_secret_access_key=CREDENTIALS["AWS_SECRET_ACCESS_KEY"],
            region_name=CREDENTIALS["AWS_DEFAULT_REGION"],
        )

    def new_bucket(self) -> str:
        name = f"planetscope-{uuid.uuid4().hex[:12]}"
        self.client().create_bucket(Bucket=name)
        return name


@contextlib.contextmanager
def moto_server(timeout_s: float = 30.0) -> Iterator[S3Server]:
    """A moto S3 server bound to 127.0.0.1 on a free port; stopped on exit."""
    import httpx

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, **CREDENTIALS},
    )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"the moto S3 server exited with {proc.returncode} at start-up")
            try:
                httpx.get(url, timeout=1.0)
                break
            except httpx.TransportError:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the moto S3 server did not answer within {timeout_s:.0f} s") from None
                time.sleep(0.1)
        yield S3Server(url, proc)
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="session")
def s3_server() -> Iterator[S3Server]:
    with moto_server() as server:
        yield server


@pytest.fixture
def s3_bucket(s3_server: S3Server, monkeypatch: pytest.MonkeyPatch) -> str:
    """``s3://<new bucket>/planetscope`` on the session's S3 server, with the AWS_* variables set for the test."""
    for name, value in s3_server.env.items():
        monkeypatch.setenv(name, value)
    return f"s3://{s3_server.new_bucket()}/planetscope"
