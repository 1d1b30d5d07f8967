"""Persistence: the SQLAlchemy 2 schema and engine (SQLite in the data directory by default, PostgreSQL by URL).

The schema is created and upgraded by Alembic (``app/persistence/migrations``); the ORM
classes here are its Python face. Raw records are not in the database: they
are content-addressed files (:mod:`app.persistence.blobs`), and a row names them by
their SHA-256.

SQLite runs in WAL mode with ``synchronous=FULL``, so a committed row is on
disk before the service answers 2xx (docs/api.md: "stores the raw record and its
metadata durably before it answers").
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    create_engine,
    event,
    text,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """A timezone-aware UTC datetime stored as naive UTC (SQLite has no zones; PostgreSQL gets the same)."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Any) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetimes are not stored; give a zone")
        return value.astimezone(dt.UTC).replace(tzinfo=None)

    def process_result_value(self, value: dt.datetime | None, dialect: Any) -> dt.datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=dt.UTC)


class Base(DeclarativeBase):
    pass


class RecordRow(Base):
    """A stored raw record: one file per distinct content."""

    __tablename__ = "records"
    sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    size_bytes: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)


class DiagnosisRow(Base):
    __tablename__ = "diagnoses"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    asset_id: Mapped[str] = mapped_column(String(64), index=True)
    measured_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    received_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    status: Mapped[str] = mapped_column(String(16), index=True)  # pending | done | failed
    state: Mapped[str | None] = mapped_column(String(16), index=True)  # normal | watch | alarm
    degree_percent: Mapped[float | None] = mapped_column(Float)
    record_sha256: Mapped[str] = mapped_column(ForeignKey("records.sha256"))
    record_info: Mapped[dict[str, Any]] = mapped_column(JSON)
    request_metadata: Mapped[dict[str, Any]] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    dedup_key: Mapped[str] = mapped_column(String(64), unique=True)  # sha256(asset, measured_at, content)
    idempotency_owner: Mapped[str] = mapped_column(String(64))
    idempotency_key: Mapped[str | None] = mapped_column(String(255))
    job_id: Mapped[str | None] = mapped_column(String(40))
    template_set_id: Mapped[str | None] = mapped_column(String(64))
    owner: Mapped[str] = mapped_column(String(64))
    #: the earlier outcomes of this record, newest last, each replaced by a re-analysis (planetscope reanalyze)
    history: Mapped[list[Any] | None] = mapped_column(JSON)
    #: a correction (POST /v1/diagnoses/{id}/corrections): the diagnosis of the same stored record whose metadata
    #: this one corrects, and the metadata fields it changed; ``superseded_by`` names the correction of this one
    #: (a superseded diagnosis stays readable, but is no longer the asset's reading)
    supersedes: Mapped[str | None] = mapped_column(String(40))
    superseded_by: Mapped[str | None] = mapped_column(String(40))
    corrected_fields: Mapped[list[Any] | None] = mapped_column(JSON)
    __table_args__ = (
        UniqueConstraint("idempotency_owner", "idempotency_key", name="uq_diagnoses_idempotency"),
        # one correction per diagnosis, whatever the number of nodes correcting it at once (NULLs are distinct)
        Index("uq_diagnoses_supersedes", "supersedes", unique=True),
        Index("ix_diagnoses_asset_measured", "asset_id", "measured_at", "id"),
        Index("ix_diagnoses_measured", "measured_at", "id"),
    )


class AssetRow(Base):
    """The fleet: one row per asset with its latest diagnosis's summary (``GET /v1/assets``).

    Derived from ``diagnoses`` only, never written by a route: :mod:`app.jobs.fleet` recomputes the rows of the
    assets whose diagnoses a transaction changed, in that transaction, just before it commits. So the fleet
    view is one indexed query of this table, filtered, sorted and counted in SQL, whatever the fleet's size
    and history."""

    __tablename__ = "assets"
    asset_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    diagnoses: Mapped[int] = mapped_column(Integer)
    latest_diagnosis_id: Mapped[str] = mapped_column(String(40))
    latest_measured_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    #: as served: the latest diagnosis's state when it is done (null: no verdict), else its status
    state: Mapped[str | None] = mapped_column(String(16))
    #: the order of severity (app.persistence.assets.STATE_RANK): alarm 5, watch 4, normal 3, pending 2, failed 1,
    #: no verdict 0
    state_rank: Mapped[int] = mapped_column(Integer)
    degree_percent: Mapped[float | None] = mapped_column(Float)
    #: degree_percent, or app.persistence.assets.NO_DEGREE when there is none: the sort key (below any degree,
    #: never null)
    degree_rank: Mapped[float] = mapped_column(Float)
    interval_percent: Mapped[list[Any] | None] = mapped_column(JSON)
    cause: Mapped[str | None] = mapped_column(String(32))
    cause_probability: Mapped[float | None] = mapped_column(Float)
    #: P(looseness) of the latest done diagnosis (its ``severity.looseness.probability``)
    looseness_probability: Mapped[float | None] = mapped_column(Float, nullable=True)
    #: the asset's condition fused over its records (model.diagnosis.condition; app.persistence.conditions) and
    #: its state: learning, normal, watch or alarm
    condition: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    condition_state: Mapped[str | None] = mapped_column(String(16), nullable=True)
    #: the sort key of the condition (app.persistence.conditions.CONDITION_RANK): alarm 4, watch 3, normal 2,
    #: learning 1, not computed 0
    condition_rank: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    #: the longest an asset may go without a record before it is silent [s], set by hand (PATCH
    #: /v1/assets/{asset_id}); null: learned from its cadence (app.persistence.outbox.expected_interval)
    expected_interval_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    #: when the asset was found silent (an ``asset.silent`` notification went out), and the newest measurement
    #: it had then; cleared by a newer record
    silent_since: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    silent_latest: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    __table_args__ = (
        Index("ix_assets_severity", "state_rank", "degree_rank", "asset_id"),
        Index("ix_assets_degree", "degree_rank", "state_rank", "asset_id"),
        Index("ix_assets_latest", "latest_measured_at", "asset_id"),
        Index("ix_assets_condition", "condition_rank", "state_rank", "degree_rank", "asset_id"),
    )


#: The queued and running re-analyses: the predicate of the partial index ix_jobs_active_reanalysis, and the terms
#: the count of an asset's ones must repeat as literals to use it (app/persistence/conditions.py)
ACTIVE_REANALYSIS = "kind = 'reanalysis' AND status IN ('queued', 'running')"


class JobRow(Base):
    __tablename__ = "jobs"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))  # diagnosis | template | simulation
    status: Mapped[str] = mapped_column(String(16), index=True)  # queued | running | done | failed | cancelled
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    result_url: Mapped[str | None] = mapped_column(String(255))
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    dedup_key: Mapped[str | None] = mapped_column(String(64), index=True)
    depends_on: Mapped[str | None] = mapped_column(String(40), index=True)
    owner: Mapped[str] = mapped_column(String(64))
    asset_id: Mapped[str | None] = mapped_column(String(64))
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    #: the node (service or worker process) whose attempt runs the job, and when it last said it still does:
    #: a running job whose heartbeat is older than PLANETSCOPE_LEASE_S is queued again by any node
    node_id: Mapped[str | None] = mapped_column(String(64))
    heartbeat_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    __table_args__ = (
        # one queued or running build per bank key, whatever the number of nodes asking at once
        Index(
            "uq_jobs_active_template",
            "dedup_key",
            unique=True,
            sqlite_where=text("kind = 'template' AND status IN ('queued', 'running')"),
            postgresql_where=text("kind = 'template' AND status IN ('queued', 'running')"),
        ),
        # an asset's queued and running re-analyses, counted as each one ends (app/persistence/conditions.py)
        Index(
            "ix_jobs_active_reanalysis",
            "asset_id",
            sqlite_where=text(ACTIVE_REANALYSIS),
            postgresql_where=text(ACTIVE_REANALYSIS),
        ),
    )


class SimulationRow(Base):
    __tablename__ = "simulations"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    status: Mapped[str] = mapped_column(String(16))  # pending | done | failed
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    job_id: Mapped[str | None] = mapped_column(String(40))
    owner: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)


class TemplateSetRow(Base):
    """The index of the template cache: one row per bank file, so that lookups never scan the directory."""

    __tablename__ = "template_sets"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)  # the bank key
    gearbox_hash: Mapped[str] = mapped_column(String(64), index=True)
    gearbox_name: Mapped[str | None] = mapped_column(String(64))
    speed_rpm: Mapped[float] = mapped_column(Float)
    power_kw: Mapped[float] = mapped_column(Float)
    fs_hz: Mapped[float] = mapped_column(Float)
    duration_s: Mapped[float] = mapped_column(Float)
    degrees: Mapped[list[Any]] = mapped_column(JSON)
    degrees_key: Mapped[str] = mapped_column(Text)
    model_version: Mapped[str] = mapped_column(String(16))
    analysis_version: Mapped[str] = mapped_column(String(16))
    build_seconds: Mapped[float] = mapped_column(Float)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)


class RateBucketRow(Base):
    """A key's request bucket shared by every API node (PLANETSCOPE_QUEUE=procrastinate; app.access.auth)."""

    __tablename__ = "rate_buckets"
    key_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    tokens: Mapped[float] = mapped_column(Float)
    updated_s: Mapped[float] = mapped_column(Float)  # the database server's clock, seconds since the epoch
    admitted: Mapped[bool] = mapped_column(Boolean)


class BaselineRow(Base):
    """An asset's own healthy reference (one per asset): per operating class, the mean and scatter of its fault
    lines and transfer-path bands (:mod:`model.diagnosis.baseline`)."""

    __tablename__ = "baselines"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    asset_id: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by: Mapped[str] = mapped_column(String(64))
    gearbox_hash: Mapped[str] = mapped_column(String(64))
    selection: Mapped[dict[str, Any]] = mapped_column(JSON)  # how the records were chosen
    classes: Mapped[dict[str, Any]] = mapped_column(JSON)  # operating class -> ClassBaseline json
    diagnosis_ids: Mapped[list[Any]] = mapped_column(JSON)
    __table_args__ = (UniqueConstraint("asset_id", name="uq_baselines_asset"),)


class AssetEventRow(Base):
    """Something done to an asset that changes what its records mean: maintenance, a replaced bearing, a
    replaced sensor. One row per (asset, type, time): a repeated post is the same event."""

    __tablename__ = "asset_events"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    asset_id: Mapped[str] = mapped_column(String(64))
    type: Mapped[str] = mapped_column(String(32))
    at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    note: Mapped[str | None] = mapped_column(String(500), nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by: Mapped[str] = mapped_column(String(64))
    __table_args__ = (
        UniqueConstraint("asset_id", "type", "at", name="uq_asset_events"),
        Index("ix_asset_events_asset_at", "asset_id", "at"),
    )


class ConditionEvidenceRow(Base):
    """What one done diagnosis tells the asset's condition: its change since the baseline it was judged against,
    as a likelihood of each degree (``severity.baseline.likelihood``, Eq. 112 of docs/model.md). Derived from the
    diagnosis's result in the transaction that writes it (:mod:`app.persistence.conditions`); a narrow row, so
    that the condition reads a year of an asset's records without their results."""

    __tablename__ = "condition_evidence"
    diagnosis_id: Mapped[str] = mapped_column(String(40), primary_key=True)
    asset_id: Mapped[str] = mapped_column(String(64))
    measured_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    baseline_id: Mapped[str] = mapped_column(String(40))
    #: the record's operating class and the identity of that class's baseline (model.diagnosis.baseline.
    #: class_reference): a change counts while the asset's baseline holds the same reference for its class
    operating_class: Mapped[str] = mapped_column(String(16))
    reference: Mapped[str] = mapped_column(String(40))
    quality: Mapped[str] = mapped_column(String(16))
    #: the degree grid's step [%] (it starts at 0) and the log likelihood at each point (null: no family reaches)
    degree_step: Mapped[float] = mapped_column(Float)
    log_likelihood: Mapped[list[Any]] = mapped_column(JSON)
    unexplained_log: Mapped[float] = mapped_column(Float)
    __table_args__ = (
        Index("ix_condition_evidence_asset", "asset_id", "measured_at"),
        # covers the count of the rows that count (app.persistence.conditions): a kept filter's check
        Index("ix_condition_evidence_class", "asset_id", "reference", "operating_class", "measured_at"),
    )


class ConditionFilterRow(Base):
    """An asset's condition filter (:class:`model.diagnosis.condition.PathFilter`) kept after its evidence up to
    ``last_at``, so that the next record costs one step of the filter and not the whole history. Derived and
    disposable: dropped in the transaction that changes evidence at or before ``last_at``, rebuilt from the
    evidence whenever it is missing or was kept under another ``key`` (baseline, episode, constants)."""

    __tablename__ = "condition_filters"
    asset_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    #: what the filter was built under (:func:`app.persistence.conditions.filter_key`)
    key: Mapped[str] = mapped_column(String(64))
    #: the newest record it has taken [s since the epoch], and how many evidence rows up to it count (any quality)
    last_at: Mapped[float] = mapped_column(Float)
    rows: Mapped[int] = mapped_column(Integer)
    state: Mapped[bytes] = mapped_column(LargeBinary)
    updated_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)


class RetiredBaselineRow(Base):
    """A baseline replaced or removed (``retired_at``), kept so that a re-analysis of a diagnosis judged against
    it is judged against it again (``planetscope reanalyze``); never served as the asset's baseline."""

    __tablename__ = "retired_baselines"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    asset_id: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    created_by: Mapped[str] = mapped_column(String(64))
    gearbox_hash: Mapped[str] = mapped_column(String(64))
    selection: Mapped[dict[str, Any]] = mapped_column(JSON)
    classes: Mapped[dict[str, Any]] = mapped_column(JSON)
    diagnosis_ids: Mapped[list[Any]] = mapped_column(JSON)
    retired_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    __table_args__ = (Index("ix_retired_baselines_asset", "asset_id"),)


class WebhookRow(Base):
    """A subscription: the URL that receives the notifications of the chosen types, assets and least state, and
    the secret their signatures are made with (Standard Webhooks; it must be read back to sign, so it is kept as
    given, and served once, at creation)."""

    __tablename__ = "webhooks"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    url: Mapped[str] = mapped_column(Text)
    #: the notification types it receives (app.persistence.outbox.TYPES)
    events: Mapped[list[Any]] = mapped_column(JSON)
    #: the assets it receives notifications of: ids, or prefixes ending in ``*``; null: every asset
    asset_ids: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    #: asset.state_changed only when the state left or entered is at least this one (normal, watch, alarm)
    min_state: Mapped[str | None] = mapped_column(String(16), nullable=True)
    secret: Mapped[str] = mapped_column(String(80))
    enabled: Mapped[bool] = mapped_column(Boolean, default=True)
    description: Mapped[str | None] = mapped_column(String(200), nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by: Mapped[str] = mapped_column(String(64))
    updated_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)


class NotificationRow(Base):
    """The outbox: one notification of something the people and systems that act must know (an asset's state
    changed, a bad record, a silent asset, a failed diagnosis or job), written in the transaction of the change
    that causes it. Its id is the ``webhook-id`` of every delivery of it."""

    __tablename__ = "notifications"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    type: Mapped[str] = mapped_column(String(32))
    asset_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    __table_args__ = (
        Index("ix_notifications_created", "created_at", "id"),
        Index("ix_notifications_asset", "asset_id", "created_at"),
    )


class DeliveryRow(Base):
    """One notification to one webhook: pending until its receiver answers 2xx (delivered), retried with
    exponential backoff and jitter until its retry window ends (dead, redeliverable). A node delivers it under
    a lease (``node_id``, ``lease_until``), and only the attempt that holds the lease records its outcome."""

    __tablename__ = "webhook_deliveries"
    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    webhook_id: Mapped[str] = mapped_column(String(40))
    notification_id: Mapped[str] = mapped_column(String(40))
    status: Mapped[str] = mapped_column(String(16))  # pending | delivered | dead
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    #: when the retry window began: the notification's creation, or the last redelivery asked for
    window_start: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    next_attempt_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    node_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    lease_until: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    last_attempt_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    last_status_code: Mapped[int | None] = mapped_column(Integer, nullable=True)
    last_error: Mapped[str | None] = mapped_column(String(300), nullable=True)
    delivered_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    __table_args__ = (
        UniqueConstraint("webhook_id", "notification_id", name="uq_webhook_deliveries"),
        Index("ix_webhook_deliveries_due", "status", "next_attempt_at"),
        Index("ix_webhook_deliveries_webhook", "webhook_id", "created_at"),
    )


def make_engine(url: str, idle_in_transaction_s: float | None = None) -> Engine:
    """An engine for ``url``; SQLite gets WAL, full fsync, foreign keys and a 30 s busy timeout.

    PostgreSQL with ``idle_in_transaction_s``: a session idle inside a transaction that long is ended by the
    server (``idle_in_transaction_session_timeout``), so a node paused or hung mid-transaction (SIGSTOP, a
    frozen VM) does not hold its row locks until it resumes: the job rows it held stay reclaimable by the
    others after their lease (PLANETSCOPE_LEASE_S)."""
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url, connect_args={"timeout": 30, "check_same_thread": False}, pool_size=8, max_overflow=16
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=FULL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        return engine
    connect_args: dict[str, Any] = {}
    if idle_in_transaction_s is not None:
        connect_args["options"] = f"-c idle_in_transaction_session_timeout={int(idle_in_transaction_s * 1000)}"
    return create_engine(url, pool_pre_ping=True, pool_size=8, max_overflow=16, connect_args=connect_args)


#: the PostgreSQL advisory lock key that serialises migrations (any 64-bit number of our own: "plnt" "mgrt")
MIGRATION_LOCK = 0x706C6E74_6D677274


def migrate(url: str) -> None:
    """Create or upgrade the schema to the newest Alembic revision.

    On PostgreSQL the upgrade runs in one transaction under a transaction-level advisory lock, so that nodes
    starting at once on an empty database migrate one after the other (the later ones find the schema at head
    and do nothing) instead of racing to create the same tables. SQLite serialises writers by itself.
    """
    from alembic import command

    config = alembic_config(url)
    if url.startswith("sqlite"):
        command.upgrade(config, "head")
        return
    engine = make_engine(url)
    try:
        with engine.begin() as connection:
            connection.exec_driver_sql(f"SELECT pg_advisory_xact_lock({MIGRATION_LOCK})")
            config.attributes["connection"] = connection
            command.upgrade(config, "head")
    finally:
        engine.dispose()


def alembic_config(url: str) -> Any:
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config
