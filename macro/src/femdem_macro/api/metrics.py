"""``/metrics`` in the Prometheus text exposition format (0.0.4), written without a client library.

The API's own numbers (runs by state, requests by route and status, run queue depth) are joined
with what the broker's metrics source reports (jobs, job latency, job queue depth, workers).
"""

from __future__ import annotations

import math
import re
import threading
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["RequestCounters", "render_metrics", "CONTENT_TYPE"]

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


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


def _escape(value: Any) -> str:
    return str(value).replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _number(value: Any) -> str:
    v = float(value)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "+Inf" if v > 0 else "-Inf"
    return repr(int(v)) if v.is_integer() and abs(v) < 2**53 else repr(v)


def _labels(labels: Mapping[str, Any]) -> str:
    if not labels:
        return ""
    return "{" + ",".join(f'{k}="{_escape(v)}"' for k, v in labels.items()) + "}"


def _family(name: str, kind: str, help_text: str, samples: Iterable[tuple[str, Mapping[str, Any], Any]]) -> list[str]:
    lines = [f"# HELP {name} {help_text}", f"# TYPE {name} {kind}"]
    lines += [f"{name}{suffix}{_labels(labels)} {_number(value)}" for suffix, labels, value in samples]
    return lines


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _broker_lines(source: Mapping[str, Any]) -> list[str]:
    lines: list[str] = []
    jobs = source.get("jobs_total")
    if isinstance(jobs, Mapping):
        lines += _family(
            "femdem_jobs_total",
            "counter",
            "RVE jobs finished by the broker, by status.",
            [("", {"status": k}, v) for k, v in sorted(jobs.items()) if _is_number(v)],
        )
    elif _is_number(jobs):
        lines += _family("femdem_jobs_total", "counter", "RVE jobs finished by the broker.", [("", {}, jobs)])
    latency = source.get("job_latency_seconds")
    if isinstance(latency, Mapping) and _is_number(latency.get("count")):
        buckets = latency.get("buckets")
        kind = "histogram" if isinstance(buckets, Mapping) else "summary"
        samples: list[tuple[str, Mapping[str, Any], Any]] = []
        if isinstance(buckets, Mapping):
            for le, n in sorted(buckets.items(), key=lambda kv: float(kv[0])):
                samples.append(("_bucket", {"le": _number(le)}, n))
            samples.append(("_bucket", {"le": "+Inf"}, latency["count"]))
        samples += [("_sum", {}, latency.get("sum", 0.0)), ("_count", {}, latency["count"])]
        lines += _family("femdem_job_latency_seconds", kind, "Time from job submission to its result, s.", samples)
    for key, name, help_text in (
        ("queue_depth", "femdem_job_queue_depth", "RVE jobs waiting for a worker."),
        ("workers", "femdem_workers", "RVE workers registered with the broker."),
    ):
        if _is_number(source.get(key)):
            lines += _family(name, "gauge", help_text, [("", {}, source[key])])
    known = {"jobs_total", "job_latency_seconds", "queue_depth", "workers"}
    for key in sorted(set(source) - known):
        if _is_number(source[key]):
            name = "femdem_broker_" + re.sub(r"[^a-zA-Z0-9_]", "_", str(key))
            lines += _family(name, "gauge", f"Broker statistic '{_escape(key)}'.", [("", {}, source[key])])
    return lines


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
    lines = _family(
        "femdem_api_runs",
        "gauge",
        "Runs held by the API, by state.",
        [("", {"state": s}, n) for s, n in sorted(runs_by_state.items())],
    )
    lines += _family("femdem_api_run_queue_depth", "gauge", "Runs waiting to execute.", [("", {}, run_queue_depth)])
    lines += _family(
        "femdem_api_requests_total",
        "counter",
        "HTTP requests handled, by route and status.",
        [("", {"method": m, "route": r, "status": s}, n) for (m, r, s), n in sorted(requests.items())],
    )
    merged = dict(source)
    if worker_count is not None and not _is_number(merged.get("workers")):
        merged["workers"] = worker_count
    lines += _broker_lines(merged)
    return "\n".join(lines) + "\n"
