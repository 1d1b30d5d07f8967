"""Prometheus metrics (``GET /metrics``), one registry per app so that tests can build many apps."""

from __future__ import annotations

from collections.abc import Callable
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
        self.simulation_seconds = Counter(
            "planetscope_simulation_seconds",
            "wall seconds spent simulating (templates and reference simulations)",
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
