"""The service's settings: environment variables with the ``PLANETSCOPE_`` prefix (docs/api.md, "Access").

Every limit the service enforces is here, with its default and unit, so that
an operator can read one page to know what a client may send.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """``PLANETSCOPE_<NAME>`` for each field (case-insensitive)."""

    model_config = SettingsConfigDict(env_prefix="PLANETSCOPE_", extra="ignore")

    data_dir: Path = Field(Path("data"), description="database (SQLite default), stored records, template cache")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default sqlite:///<data_dir>/planetscope.db")
    api_keys_file: Path | None = Field(None, description="JSON keys file (app/access/keys.py); none: open, loopback")
    workers: int | None = Field(None, ge=1, le=64, description="worker processes (default: the core count)")
    sync_budget_s: float = Field(
        20.0, ge=0, le=600, description="longest a POST waits for its result before answering 202 [s]"
    )
    max_upload_mb: float = Field(64.0, gt=0, le=4096, description="largest record upload [MiB]")
    max_json_kb: float = Field(1024.0, gt=0, le=65536, description="largest JSON request body [KiB]")
    max_samples: int = Field(32 * 2**20, ge=16, description="most samples in one record")
    max_duration_s: float = Field(3600.0, gt=0, description="longest record [s]")
    min_fs_hz: float = Field(100.0, gt=0, description="lowest sampling rate accepted [Hz]")
    max_fs_hz: float = Field(100_000.0, gt=0, description="highest sampling rate accepted [Hz]")
    body_idle_timeout_s: float = Field(
        30.0, gt=0, le=3600, description="longest wait for the next part of a request body [s]"
    )
    max_connections: int = Field(1000, ge=1, description="open connections served at once (503 beyond)")
    max_simulation_s: float = Field(120.0, gt=0, description="longest simulated record [s]")
    worker_memory_mb: float = Field(
        1536.0,
        gt=0,
        description="memory one simulation may take in a worker [MiB]; bounds its samples (app/jobs/cost.py)",
    )
    max_job_seconds: float = Field(
        300.0, gt=0, description="estimated worker time one simulation may take [s] (app/jobs/cost.py)"
    )
    header_timeout_s: float = Field(
        10.0,
        gt=0,
        le=600,
        description="longest wait for a request's headers, from its first byte or the "
        "connection's start [s] (408 beyond)",
    )
    ready_queue_s: float = Field(
        10.0,
        gt=0,
        description="/readyz answers 503 (workers saturated) while a diagnosis has waited this long for a worker [s]",
    )
    reserved_diagnosis_workers: int = Field(
        1, ge=0, description="workers that only diagnoses and spectra may use (kept below the pool's size)"
    )
    rate_limit_per_minute: float = Field(6000.0, gt=0, description="requests per key per minute (token bucket)")
    rate_burst: float = Field(200.0, ge=1, description="requests a key may send at once before the rate applies")
    job_quota_per_key: int = Field(4, ge=1, description="simulation/template jobs one key may have queued or running")
    max_list_limit: int = Field(500, ge=1, description="largest page of a list answer")
    clock_skew_s: float = Field(300.0, ge=0, description="how far in the future a measured_at may lie [s]")
    log_level: str = Field("INFO", description="logging level of the JSON logs")
    min_free_mb: float = Field(
        256.0,
        ge=0,
        description="free space the data directory's disk keeps [MiB]: below it every storing POST/PUT is 507 and "
        "/readyz is 503 (four 64 MiB uploads, with their database rows and temporary files)",
    )
    orphan_grace_s: float = Field(
        600.0,
        ge=0,
        description="a stored record file with no database row is deleted once it is this old [s] (a post writes "
        "its file before its row; the sweep runs at start and every 10 minutes)",
    )
    bind_host: str = Field(
        "127.0.0.1",
        description="the address the service is bound to (`planetscope serve --host` sets it); its name, when it is "
        "one, is a Host the service answers",
    )
    allowed_hosts: str = Field(
        "",
        description="comma-separated further Host names the service answers (the names a proxy or DNS gives it), "
        "besides IP literals, localhost and the bound name; * answers any Host",
    )
    # ------------------------------------------------------------ several nodes (README, "Several nodes")
    queue: str = Field(
        "local",
        description="local: each serve process runs the jobs on its own worker pool; procrastinate: serve "
        "answers the API and `planetscope worker` processes run the jobs (PostgreSQL only)",
    )
    node_id: str | None = Field(
        None,
        max_length=64,
        description="this node's name in the job rows (default: host name, process id and a random suffix); "
        "a stable one lets a restarted node take its own running jobs back at once",
    )
    lease_s: float = Field(
        30.0,
        ge=3,
        le=3600,
        description="a running job whose node has not renewed its heartbeat for this long is queued again by "
        "any node [s]; heartbeats are sent every lease_s / 6",
    )
    job_poll_s: float = Field(
        0.5, gt=0, le=10, description="how often a waiting request re-reads its job's row, for jobs run elsewhere [s]"
    )
    blob_url: str | None = Field(
        None,
        description="where records, simulations and template banks are kept: file:///folder (default: the data "
        "dir) or s3://bucket/prefix (credentials and endpoint from the usual AWS_* variables)",
    )
    s3_endpoint_url: str | None = Field(
        None, description="the S3-compatible store's URL (default: AWS_ENDPOINT_URL, else AWS itself)"
    )

    webhook_allowed_networks: str = Field(
        "",
        description="networks webhooks may be delivered to although they are not public (comma-separated CIDRs, "
        "e.g. 10.20.0.0/16); empty: public addresses only (app/core/netguard.py)",
    )
    webhook_timeout_s: float = Field(10.0, gt=0, le=120, description="how long a webhook receiver may take [s]")
    webhook_retry_s: float = Field(
        86400.0,
        gt=0,
        le=7 * 86400,
        description="how long a notification is retried at one webhook before it is dead-lettered [s]",
    )
    webhook_poll_s: float = Field(1.0, gt=0, le=60, description="how often the due deliveries are looked for [s]")
    notification_retention_days: float = Field(
        30.0, gt=0, description="delivered notifications older than this are deleted [days]; dead ones are kept"
    )

    metrics_port: int | None = Field(
        None,
        ge=1,
        le=65535,
        description="a `planetscope worker` node serves its /metrics (the jobs it ran: their durations and "
        "outcomes) on this port; unset: none (the service serves /metrics on its own port)",
    )
    metrics_host: str = Field("127.0.0.1", description="the address a worker node's /metrics binds (0.0.0.0: all)")
    opcua_url: str | None = Field(
        None,
        description="serve the fleet as an OPC UA address space on this endpoint too, e.g. "
        "opc.tcp://0.0.0.0:4840/planetscope (the opcua extra; app/web/opcua.py)",
    )
    opcua_allow_anonymous: bool = Field(False, description="OPC UA sessions without a key: read every asset")
    opcua_poll_s: float = Field(5.0, gt=0, le=600, description="how often the OPC UA values follow the fleet [s]")
    opcua_certificate: Path | None = Field(
        None, description="the OPC UA server's certificate (DER); default: a self-signed one in the data dir"
    )
    opcua_private_key: Path | None = Field(None, description="its private key (PEM)")

    @field_validator("webhook_allowed_networks")
    @classmethod
    def _networks(cls, value: str) -> str:
        from app.core.netguard import parse_networks

        parse_networks(value)  # a bad CIDR stops the service at its start, naming it
        return value

    @property
    def webhook_networks(self) -> tuple[Any, ...]:
        from app.core.netguard import parse_networks

        return parse_networks(self.webhook_allowed_networks)

    @field_validator("api_keys_file", mode="before")
    @classmethod
    def _keys_file(cls, value: object) -> object:
        # an empty variable would be Path("."), the working directory: a service that answers 503 to every call
        if isinstance(value, str) and not value.strip():
            raise ValueError(
                "set but empty: unset it for an open service (loopback only), or give the keys file's path"
            )
        if value is not None and Path(str(value)).is_dir():
            raise ValueError("a directory, not a keys file: give the keys file's path")
        return value

    @field_validator("queue")
    @classmethod
    def _queue(cls, value: str) -> str:
        value = value.lower()
        if value not in ("local", "procrastinate"):
            raise ValueError("local or procrastinate")
        return value

    @field_validator("log_level")
    @classmethod
    def _level(cls, value: str) -> str:
        value = value.upper()
        if value not in ("DEBUG", "INFO", "WARNING", "ERROR"):
            raise ValueError("one of DEBUG, INFO, WARNING, ERROR")
        return value

    @property
    def proxied_names(self) -> frozenset[str]:
        """The lower-case names of ``allowed_hosts``."""
        return frozenset(n.strip().lower().rstrip(".") for n in self.allowed_hosts.split(",") if n.strip())

    @property
    def host_names(self) -> frozenset[str]:
        """The lower-case Host names the service answers besides IP literals and ``localhost``."""
        return self.proxied_names | {self.bind_host.strip().lower().strip("[]")}

    @property
    def worker_count(self) -> int:
        return self.workers or os.cpu_count() or 1

    @property
    def sqlalchemy_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'planetscope.db').resolve()}"

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 2**20)

    @property
    def min_free_bytes(self) -> int:
        return int(self.min_free_mb * 2**20)

    @property
    def max_json_bytes(self) -> int:
        return int(self.max_json_kb * 2**10)

    @property
    def records_dir(self) -> Path:
        return self.data_dir / "records"

    @property
    def templates_dir(self) -> Path:
        return self.data_dir / "templates"

    @property
    def simulations_dir(self) -> Path:
        return self.data_dir / "simulations"
