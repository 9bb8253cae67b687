"""Adapters from a running :class:`femdem_protocol.broker.Broker` to the API's injectable sources.

Duck-typed: a broker needs ``stats() -> dict[str, int]`` and ``worker_count() -> int``; a
``workers() -> list[dict]``, a ``queue_depth()`` and a ``latency()`` method are used when present.
"""

from __future__ import annotations

from typing import Any

from .deps import MetricsSource, WorkersSource

__all__ = ["broker_metrics_source", "broker_workers_source"]


def broker_metrics_source(broker: Any) -> MetricsSource:
    """``/metrics`` numbers from the broker's counters.

    ``jobs_total`` is ``{"done": stats["done"], "failed": Σ stats["failed_*"]}``, ``workers`` the
    live worker count, ``queue_depth`` the broker's when it reports one; every other counter is
    passed through (exported as ``femdem_broker_<name>``).
    """

    def source() -> dict[str, Any]:
        stats = dict(broker.stats())
        failed = sum(v for k, v in stats.items() if k.startswith("failed_"))
        out: dict[str, Any] = {k: v for k, v in stats.items() if k != "done" and not k.startswith("failed_")}
        out["jobs_total"] = {"done": stats.get("done", 0), "failed": failed}
        out["workers"] = broker.worker_count()
        if callable(getattr(broker, "queue_depth", None)):
            out["queue_depth"] = broker.queue_depth()
        if callable(getattr(broker, "latency", None)):
            out["job_latency_seconds"] = broker.latency()
        return out

    return source


def broker_workers_source(broker: Any) -> WorkersSource:
    """The registered workers: the broker's ``workers()`` if it has one, else one anonymous entry per worker."""

    def source() -> list[dict[str, Any]]:
        if callable(getattr(broker, "workers", None)):
            return [dict(w) for w in broker.workers()]
        return [{"name": f"worker-{k + 1}"} for k in range(broker.worker_count())]

    return source
