"""``/v1/runs``: submit, list, inspect, cancel and resume runs, and follow their events."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response, status
from fastapi.responses import StreamingResponse

from ..deps import ManagerDep, SettingsDep, StoreDep, TokenGuard
from ..run_views import run_public
from ..scene_input import run_create_from_body
from ..schemas import RunPublic, RunsPublic, RunState
from ..sse import event_stream, parse_last_event_id

__all__ = ["router"]

router = APIRouter()

_SCENE_BODY = {
    "description": "A scene as JSON, or as TOML with Content-Type application/toml.",
    "content": {"application/json": {"schema": {"type": "object"}}, "application/toml": {"schema": {"type": "string"}}},
    "required": True,
}


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=RunPublic, dependencies=[TokenGuard],
             openapi_extra={"requestBody": _SCENE_BODY},
             responses={422: {"description": "Invalid scene; each entry names the field."},
                        413: {"description": "Body too large."}, 401: {"description": "Token required."}})
async def create_run(request: Request, response: Response, store: StoreDep, manager: ManagerDep,
                     idempotency_key: Annotated[str | None, Header(max_length=200)] = None) -> RunPublic:
    """Queue a run of the scene in the body; the ``Location`` header names the new run.

    With an ``Idempotency-Key`` header, repeating the request returns the same run; the same key
    with a different scene is refused with 422.
    """
    new = run_create_from_body(await request.body(), request.headers.get("content-type", ""), idempotency_key)
    run, created = store.create(new)
    if created:
        manager.submit(run.id)
    else:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = str(request.url_for("get_run", run_id=run.id).path)
    return run_public(run)


@router.get("", response_model=RunsPublic)
def list_runs(store: StoreDep, state: RunState | None = None, limit: Annotated[int, Query(ge=1, le=1000)] = 100,
              offset: Annotated[int, Query(ge=0)] = 0) -> RunsPublic:
    """Runs, newest first, optionally only those in ``state``."""
    runs, count = store.page(state, limit, offset)
    return RunsPublic(data=[run_public(r) for r in runs], count=count)


@router.get("/{run_id}", response_model=RunPublic)
def get_run(run_id: str, store: StoreDep) -> RunPublic:
    """One run: state, latest step and load factor, progress, Newton iterations and time breakdown."""
    return run_public(store.get(run_id))


@router.post("/{run_id}/cancel", status_code=status.HTTP_202_ACCEPTED, response_model=RunPublic,
             dependencies=[TokenGuard], responses={409: {"description": "The run has already finished."}})
def cancel_run(run_id: str, manager: ManagerDep) -> RunPublic:
    """Cancel a run: at once if it waits, at the executor's next check if it runs."""
    return run_public(manager.cancel(run_id))


@router.post("/{run_id}/resume", status_code=status.HTTP_202_ACCEPTED, response_model=RunPublic,
             dependencies=[TokenGuard], responses={409: {"description": "The run is not interrupted."}})
def resume_run(run_id: str, manager: ManagerDep) -> RunPublic:
    """Queue an interrupted run again; the executor continues from what it left in the run's folder."""
    return run_public(manager.resume(run_id))


@router.get("/{run_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}, "description": "The run's events (SSE)."}})
def run_events(request: Request, run_id: str, store: StoreDep, settings: SettingsDep,
               last_event_id: Annotated[str | None, Header()] = None,
               after: Annotated[int | None, Query(ge=0, description="Resume after this event id.")] = None,
               ) -> StreamingResponse:
    """The run's events as Server-Sent Events, from the first one or after ``Last-Event-ID``."""
    store.get(run_id)
    stream = event_stream(request, store, run_id, parse_last_event_id(last_event_id, after),
                          settings.sse_poll_s, settings.sse_heartbeat_s)
    return StreamingResponse(stream, media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
