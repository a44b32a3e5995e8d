"""Prometheus metrics, namespaced `metacontroller_`, on a registry per server (tests run several)."""

from collections.abc import Callable

from prometheus_client import CollectorRegistry, Gauge, Histogram, generate_latest
from prometheus_client.core import GaugeMetricFamily

from metacontroller.service.stores.records import JOB_STATUSES, JobStatus

JobCounts = Callable[[tuple[JobStatus, ...]], dict[JobStatus, int]]
LATENCY_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0)


class _JobCounts:
    """Collected at scrape time from the job store, so counts survive restarts and agree with it."""

    def __init__(self, counts: JobCounts) -> None:
        self._counts = counts

    def collect(self):
        family = GaugeMetricFamily("metacontroller_jobs", "Fine-tuning jobs by status.", labels=["status"])
        for status, n in self._counts(JOB_STATUSES).items():
            family.add_metric([status], n)
        yield family


class Metrics:
    def __init__(self, job_counts: JobCounts, active_sessions: Callable[[], int]) -> None:
        self.registry = CollectorRegistry()
        self.request_seconds = Histogram(
            "metacontroller_request_seconds",
            "Request latency by transport, operation and status.",
            ["transport", "operation", "status"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.step_seconds = Histogram(
            "metacontroller_step_seconds",
            "Server time to compute one action, by transport.",
            ["transport"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.batch_sessions = Histogram(
            "metacontroller_batch_sessions",
            "Sessions stepped together in one batched step.",
            buckets=(1, 2, 4, 8, 12, 16, 24, 32, 64),
            registry=self.registry,
        )
        self.batch_cpu_seconds = Histogram(
            "metacontroller_batch_cpu_seconds",
            "CPU time of one batched step on its worker thread.",
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        sessions = Gauge("metacontroller_active_sessions", "Open control sessions.", registry=self.registry)
        sessions.set_function(active_sessions)
        self.registry.register(_JobCounts(job_counts))

    def exposition(self) -> bytes:
        return generate_latest(self.registry)
