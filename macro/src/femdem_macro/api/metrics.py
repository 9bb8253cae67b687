"""``/metrics`` in the Prometheus text exposition format (0.0.4), written by ``prometheus-client``.

The API's own numbers (runs by state, requests by route and status, run queue depth) are joined
with what the broker's metrics source reports (jobs, job latency, job queue depth, workers). The
numbers are read when ``/metrics`` is asked for (runs from the database, the broker's counters), so
they are handed to ``prometheus-client`` as metric families of a one-off collector
(:class:`_Snapshot`) rather than kept in its instrumented counters; it escapes, formats and names
the samples (a counter ``femdem_jobs`` is exposed as ``femdem_jobs_total``).
"""

from __future__ import annotations

import re
import threading
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

from prometheus_client import generate_latest
from prometheus_client.core import (
    CounterMetricFamily,
    GaugeMetricFamily,
    HistogramMetricFamily,
    Metric,
    SummaryMetricFamily,
)
from prometheus_client.exposition import CONTENT_TYPE_PLAIN_0_0_4
from prometheus_client.registry import Collector

__all__ = ["RequestCounters", "render_metrics", "CONTENT_TYPE"]

CONTENT_TYPE = CONTENT_TYPE_PLAIN_0_0_4
"""``text/plain; version=0.0.4; charset=utf-8``."""


class RequestCounters:
    """Thread-safe count of handled requests by ``(method, route template, status code)``."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: Counter[tuple[str, str, int]] = Counter()

    def add(self, method: str, route: str, status: int) -> None:
        """Count one request."""
        with self._lock:
            self._counts[(method, route, status)] += 1

    def snapshot(self) -> dict[tuple[str, str, int], int]:
        """A copy of the counts."""
        with self._lock:
            return dict(self._counts)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _gauge(name: str, help_text: str, value: Any) -> GaugeMetricFamily:
    return GaugeMetricFamily(name, help_text, value=float(value))


def _latency_family(latency: Any) -> Metric | None:
    """``femdem_job_latency_seconds``: a histogram when the source gives ``buckets`` ({upper bound
    [s]: cumulative count}), else a summary (count and sum); None without a count."""
    if not isinstance(latency, Mapping) or not _is_number(latency.get("count")):
        return None
    name, help_text = "femdem_job_latency_seconds", "Time from job submission to its result, s."
    total, count = float(latency.get("sum", 0.0)), latency["count"]
    buckets = latency.get("buckets")
    if isinstance(buckets, Mapping):
        pairs = sorted((float(le), float(n)) for le, n in buckets.items())
        bounds = [(repr(le), n) for le, n in pairs if le != float("inf")] + [("+Inf", float(count))]
        return HistogramMetricFamily(name, help_text, buckets=bounds, sum_value=total)
    return SummaryMetricFamily(name, help_text, count_value=int(count), sum_value=total)


def _broker_families(source: Mapping[str, Any]) -> list[Metric]:
    families: list[Metric] = []
    jobs = source.get("jobs_total")
    if isinstance(jobs, Mapping):
        by_status = CounterMetricFamily("femdem_jobs", "RVE jobs finished by the broker, by status.", labels=["status"])
        for k, v in sorted(jobs.items()):
            if _is_number(v):
                by_status.add_metric([str(k)], float(v))
        families.append(by_status)
    elif isinstance(jobs, (int, float)) and _is_number(jobs):
        families.append(CounterMetricFamily("femdem_jobs", "RVE jobs finished by the broker.", value=float(jobs)))
    latency = _latency_family(source.get("job_latency_seconds"))
    if latency is not None:
        families.append(latency)
    for key, name, help_text in (
        ("queue_depth", "femdem_job_queue_depth", "RVE jobs waiting for a worker."),
        ("workers", "femdem_workers", "RVE workers registered with the broker."),
    ):
        if _is_number(source.get(key)):
            families.append(_gauge(name, help_text, source[key]))
    known = {"jobs_total", "job_latency_seconds", "queue_depth", "workers"}
    for key in sorted(set(source) - known):
        if _is_number(source[key]):
            name = "femdem_broker_" + re.sub(r"[^a-zA-Z0-9_]", "_", str(key))
            families.append(_gauge(name, f"Broker statistic '{key}'.", source[key]))
    return families


class _Snapshot(Collector):
    """A collector that yields the metric families it was made with (one ``/metrics`` answer)."""

    def __init__(self, families: Iterable[Metric]) -> None:
        self.families = list(families)

    def collect(self) -> Iterable[Metric]:
        return iter(self.families)


def render_metrics(
    runs_by_state: Mapping[str, int],
    requests: Mapping[tuple[str, str, int], int],
    run_queue_depth: int,
    source: Mapping[str, Any],
    worker_count: int | None,
) -> str:
    """The full ``/metrics`` page.

    Parameters
    ----------
    runs_by_state : {state: number of runs}
    requests : {(method, route, status): count}
    run_queue_depth : runs waiting to execute
    source : the broker metrics source's dict (see :mod:`femdem_macro.api.deps`)
    worker_count : workers from the registry, used when ``source`` has no ``workers``
    """
    runs = GaugeMetricFamily("femdem_api_runs", "Runs held by the API, by state.", labels=["state"])
    for state, n in sorted(runs_by_state.items()):
        runs.add_metric([str(state)], float(n))
    handled = CounterMetricFamily(
        "femdem_api_requests", "HTTP requests handled, by route and status.", labels=["method", "route", "status"]
    )
    for (method, route, status), n in sorted(requests.items()):
        handled.add_metric([method, route, str(status)], float(n))
    merged = dict(source)
    if worker_count is not None and not _is_number(merged.get("workers")):
        merged["workers"] = worker_count
    families: list[Metric] = [
        runs,
        _gauge("femdem_api_run_queue_depth", "Runs waiting to execute.", run_queue_depth),
        handled,
        *_broker_families(merged),
    ]
    return generate_latest(_Snapshot(families)).decode("utf-8")
