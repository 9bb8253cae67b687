"""Injectable pieces of the API and the ``Annotated`` dependencies the routes ask for.

The three callables a deployment plugs in:

* :class:`Executor` — runs one scene to the end (``femdem_macro.runner.execute`` by default).
* :data:`WorkersSource` — ``() -> list[dict]``, the broker's registered workers; each dict has at
  least ``name`` (other keys such as ``capacity``, ``inflight``, ``draining`` are passed through).
* :data:`MetricsSource` — ``() -> dict``, the broker's numbers for ``/metrics``; the keys read
  are ``jobs_total`` (a number or ``{status: count}``), ``job_latency_seconds``
  (``{"count": n, "sum": s}``, optionally ``"buckets": {le: cumulative count}``), ``queue_depth``
  and ``workers``; any other numeric key is exported as a gauge ``femdem_broker_<key>``.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import Depends, Header, HTTPException, Request, status

from .config import Settings
from .executor import EventSink, Executor, default_executor
from .metrics import RequestCounters
from .run_manager import RunManager
from .run_store import RunStore
from .uploads import UploadArea

__all__ = [
    "Executor",
    "EventSink",
    "WorkersSource",
    "MetricsSource",
    "default_executor",
    "no_workers",
    "no_metrics",
    "SettingsDep",
    "StoreDep",
    "ManagerDep",
    "WorkersSourceDep",
    "MetricsSourceDep",
    "CountersDep",
    "UploadsDep",
    "require_token",
    "TokenGuard",
]

WorkersSource = Callable[[], list[dict[str, Any]]]
MetricsSource = Callable[[], dict[str, Any]]


def no_workers() -> list[dict[str, Any]]:
    """Worker registry of an API without a broker: nobody."""
    return []


def no_metrics() -> dict[str, Any]:
    """Metrics source of an API without a broker: nothing."""
    return {}


def _settings(request: Request) -> Settings:
    return request.app.state.settings


def _store(request: Request) -> RunStore:
    return request.app.state.run_store


def _manager(request: Request) -> RunManager:
    return request.app.state.run_manager


def _workers_source(request: Request) -> WorkersSource:
    return request.app.state.workers_source


def _metrics_source(request: Request) -> MetricsSource:
    return request.app.state.metrics_source


def _counters(request: Request) -> RequestCounters:
    return request.app.state.request_counters


def _uploads(request: Request) -> UploadArea:
    return request.app.state.uploads


SettingsDep = Annotated[Settings, Depends(_settings)]
StoreDep = Annotated[RunStore, Depends(_store)]
ManagerDep = Annotated[RunManager, Depends(_manager)]
WorkersSourceDep = Annotated[WorkersSource, Depends(_workers_source)]
MetricsSourceDep = Annotated[MetricsSource, Depends(_metrics_source)]
CountersDep = Annotated[RequestCounters, Depends(_counters)]
UploadsDep = Annotated[UploadArea, Depends(_uploads)]


def require_token(settings: SettingsDep, authorization: Annotated[str | None, Header()] = None) -> None:
    """Refuse a mutating request with 401 unless it carries ``Authorization: Bearer <token>``.

    Does nothing when no token is configured.
    """
    if settings.token is None:
        return
    expected = settings.token.get_secret_value()
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not secrets.compare_digest(given.strip().encode(), expected.encode()):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "a valid bearer token is required", headers={"WWW-Authenticate": "Bearer"}
        )


TokenGuard = Depends(require_token)
