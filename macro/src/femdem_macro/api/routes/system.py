"""Operational endpoints: ``/healthz``, ``/readyz``, ``/metrics``, ``/v1/workers`` and ``/v1/stats``."""

from __future__ import annotations

import time

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse, PlainTextResponse

from ..deps import CountersDep, ManagerDep, MetricsSourceDep, StoreDep, WorkersSourceDep
from ..metrics import CONTENT_TYPE, render_metrics
from ..schemas import StatsPublic, WorkerPublic, WorkersPublic

__all__ = ["probes", "router"]

probes = APIRouter()
router = APIRouter()


@probes.get("/healthz")
def healthz() -> dict:
    """Liveness: the process answers."""
    return {"status": "ok"}


@probes.get("/readyz", responses={503: {"description": "Not ready."}})
def readyz(store: StoreDep, manager: ManagerDep, workers_source: WorkersSourceDep) -> JSONResponse:
    """Readiness: the run database answers, the execution threads and the broker loop are alive."""
    checks = {"database": True, "run_threads": manager.alive, "broker": True}
    try:
        store.count_by_state()
    except Exception:  # any database failure means not ready
        checks["database"] = False
    try:
        workers_source()  # a broker whose loop died raises BrokerStopped here
    except Exception:
        checks["broker"] = False
    ready = all(checks.values())
    return JSONResponse(
        {"status": "ready" if ready else "not ready", "checks": checks}, status_code=200 if ready else 503
    )


def _workers(source: WorkersSourceDep) -> list[dict]:
    try:
        return list(source())
    except Exception as exc:
        raise HTTPException(503, f"the worker registry is unavailable: {exc}") from None


def _metrics(source: MetricsSourceDep) -> dict:
    try:
        return dict(source())
    except Exception:  # a broken source must not take /metrics down
        return {}


@probes.get("/metrics", response_class=PlainTextResponse)
def metrics(
    store: StoreDep,
    manager: ManagerDep,
    counters: CountersDep,
    workers_source: WorkersSourceDep,
    metrics_source: MetricsSourceDep,
) -> PlainTextResponse:
    """Prometheus text: runs by state, requests, run queue depth, and the broker's jobs, latency and workers."""
    try:
        worker_count: int | None = len(workers_source())
    except Exception:
        worker_count = None
    text = render_metrics(
        store.count_by_state(), counters.snapshot(), manager.queue_depth(), _metrics(metrics_source), worker_count
    )
    return PlainTextResponse(text, media_type=CONTENT_TYPE)


@router.get("/workers", response_model=WorkersPublic, response_model_exclude_unset=True)
def list_workers(workers_source: WorkersSourceDep) -> WorkersPublic:
    """The RVE workers registered with the broker: name, ``state`` (busy, idle, draining),
    capacity, jobs in flight and which (the keys the broker gives)."""
    workers = [WorkerPublic(**w) for w in _workers(workers_source)]
    return WorkersPublic(data=workers, count=len(workers))


@router.get("/stats", response_model=StatsPublic)
def stats(
    request: Request, store: StoreDep, workers_source: WorkersSourceDep, metrics_source: MetricsSourceDep
) -> StatsPublic:
    """Dashboard numbers: runs by state, workers, job queue depth and job throughput."""
    source = _metrics(metrics_source)
    jobs = source.get("jobs_total")
    jobs_total = float(sum(jobs.values())) if isinstance(jobs, dict) else (float(jobs) if jobs is not None else None)
    jobs_per_s = None
    now = time.monotonic()
    previous = getattr(request.app.state, "last_jobs_sample", None)
    if jobs_total is not None:
        if previous is not None and now > previous[0]:
            jobs_per_s = max(jobs_total - previous[1], 0.0) / (now - previous[0])
        request.app.state.last_jobs_sample = (now, jobs_total)
    try:
        worker_count = len(workers_source())
    except Exception:
        worker_count = int(source.get("workers", 0) or 0)
    queue_depth = source.get("queue_depth")
    return StatsPublic(
        runs_by_state=store.count_by_state(),
        workers=worker_count,
        queue_depth=float(queue_depth) if queue_depth is not None else None,
        jobs_total=jobs_total,
        jobs_per_s=jobs_per_s,
    )
