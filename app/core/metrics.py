"""Prometheus metrics (``GET /metrics``), one registry per app so that tests can build many apps."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram
from prometheus_client.core import GaugeMetricFamily


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "planetscope_http_requests",
            "HTTP requests by route, method and status",
            ["route", "method", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "planetscope_http_request_duration_seconds",
            "HTTP request latency [s] by route",
            ["route", "method"],
            registry=self.registry,
            buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60),
        )
        self.template_cache = Counter(
            "planetscope_template_cache",
            "template bank lookups by result (hit, miss)",
            ["result"],
            registry=self.registry,
        )
        self.diagnoses = Counter(
            "planetscope_diagnosis_runs", "diagnosis job runs by outcome", ["outcome"], registry=self.registry
        )
        #: a diagnosis from its acceptance (the job's creation) to its outcome, by phase (``queue``: waiting for
        #: a worker, and for its templates when they were built; ``compute``: the analysis that decided it;
        #: ``total``) and outcome (``done``, ``refused``: the record cannot be analysed)
        self.diagnosis_duration = Histogram(
            "planetscope_diagnosis_duration_seconds",
            "a diagnosis from acceptance to its outcome [s], by phase (queue, compute, total) and outcome",
            ["phase", "outcome"],
            registry=self.registry,
            buckets=(0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 20, 30, 60, 120, 300, 600, 1800),
        )
        self.simulation_seconds = Counter(
            "planetscope_simulation_seconds",
            "wall seconds spent simulating (templates and reference simulations)",
            registry=self.registry,
        )
        self.webhook_deliveries = Counter(
            "planetscope_webhook_deliveries",
            "webhook delivery attempts by outcome (delivered, retry, dead: dead-lettered)",
            ["outcome"],
            registry=self.registry,
        )
        self._gate_waiting = 0

    def queue_depth_hint(self, waiting: int) -> None:
        self._gate_waiting = waiting

    def add_database_gauges(self, counts: Callable[[], tuple[dict[str, int], dict[str, int]]]) -> None:
        """Gauges read from the database at each scrape: diagnoses by state, jobs by status."""
        metrics = self

        class _Collector:
            def collect(self) -> Any:
                diagnoses, jobs = counts()
                by_state = GaugeMetricFamily("planetscope_diagnoses", "stored diagnoses by state", labels=["state"])
                for state, n in sorted(diagnoses.items()):
                    by_state.add_metric([state], n)
                yield by_state
                queue = GaugeMetricFamily(
                    "planetscope_jobs", "jobs by status (queued is the queue depth)", labels=["status"]
                )
                for status, n in sorted(jobs.items()):
                    queue.add_metric([status], n)
                yield queue
                waiting = GaugeMetricFamily("planetscope_pool_waiting_tasks", "tasks waiting for a worker process")
                waiting.add_metric([], metrics._gate_waiting)
                yield waiting

        self.registry.register(_Collector())

    def add_delivery_gauges(self, counts: Callable[[], dict[str, int]]) -> None:
        """The stored webhook deliveries by status (pending, delivered, dead), read at each scrape: the dead
        letters' alert rule reads ``planetscope_webhook_deliveries_stored{status="dead"}``."""

        class _Collector:
            def collect(self) -> Any:
                stored = GaugeMetricFamily(
                    "planetscope_webhook_deliveries_stored",
                    "stored webhook deliveries by status (dead: dead-lettered, redeliverable)",
                    labels=["status"],
                )
                for status, n in sorted(counts().items()):
                    stored.add_metric([status], n)
                yield stored

        self.registry.register(_Collector())

    def add_asset_gauges(self, read: Callable[[], Iterable[Any]]) -> None:
        """Per-asset gauges read from the fleet table at each scrape (``read()`` gives objects with
        ``asset_id``, ``state``, ``degree_percent``, ``looseness_probability``, ``latest_measured_at`` and
        ``has_baseline``, ``condition_state``): one series per asset and gauge, so 6 × the fleet's size (docs/api.md,
        "GET /metrics")."""

        class _Collector:
            def collect(self) -> Any:
                state = GaugeMetricFamily(
                    "planetscope_asset_state", "the asset's state: 0 normal, 1 watch, 2 alarm", labels=["asset_id"]
                )
                degree = GaugeMetricFamily(
                    "planetscope_asset_degree_percent", "the asset's looseness degree [%]", labels=["asset_id"]
                )
                loose = GaugeMetricFamily(
                    "planetscope_asset_looseness_probability", "the asset's P(looseness)", labels=["asset_id"]
                )
                seen = GaugeMetricFamily(
                    "planetscope_asset_last_measurement_timestamp_seconds",
                    "when the asset's newest record was measured [Unix s]; time() minus it is its silence",
                    labels=["asset_id"],
                )
                baseline = GaugeMetricFamily(
                    "planetscope_asset_baseline", "1 when the asset has a baseline, else 0", labels=["asset_id"]
                )
                condition = GaugeMetricFamily(
                    "planetscope_asset_condition_state",
                    "the asset's condition fused over its records: 0 normal, 1 watch, 2 alarm (none while learning)",
                    labels=["asset_id"],
                )
                for asset in read():
                    labels = [asset.asset_id]
                    if asset.state in STATE_VALUE:
                        state.add_metric(labels, STATE_VALUE[asset.state])
                    if asset.degree_percent is not None:
                        degree.add_metric(labels, asset.degree_percent)
                    if asset.looseness_probability is not None:
                        loose.add_metric(labels, asset.looseness_probability)
                    seen.add_metric(labels, asset.latest_measured_at.timestamp())
                    baseline.add_metric(labels, 1.0 if asset.has_baseline else 0.0)
                    if getattr(asset, "condition_state", None) in STATE_VALUE:
                        condition.add_metric(labels, STATE_VALUE[asset.condition_state])
                yield from (state, degree, loose, seen, baseline, condition)

        self.registry.register(_Collector())


#: the value of ``planetscope_asset_state`` by state (an asset pending, failed or without a verdict has none)
STATE_VALUE = {"normal": 0.0, "watch": 1.0, "alarm": 2.0}
