"""``/v1/runs``: submit, list, inspect, cancel and resume runs, and follow their events."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Path, Query, Request, Response, status
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from ..deps import ManagerDep, SettingsDep, StoreDep, TokenGuard, UploadsDep
from ..responses import MAX_SEQ, SCENE_BODY, SSE_CONTENT, refusals
from ..run_views import run_public
from ..scene_input import run_create_from_body
from ..schemas import RunPublic, RunsPublic, RunState
from ..sse import event_response, parse_last_event_id
from ..uploads import check_scene_files, copy_run_inputs, resolve_scene_files

__all__ = ["router"]

router = APIRouter()

RunId = Annotated[str, Path(min_length=1, max_length=64, description="The run's id (from POST /v1/runs).")]


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RunPublic,
    dependencies=[TokenGuard],
    openapi_extra={"requestBody": SCENE_BODY},
    responses=refusals(401, 413, 415, _422="Invalid scene (or file it names); each entry names the field."),
)
async def create_run(
    request: Request,
    response: Response,
    store: StoreDep,
    manager: ManagerDep,
    settings: SettingsDep,
    uploads: UploadsDep,
    idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
) -> RunPublic:
    """Queue a run of the scene in the body; the ``Location`` header names the new run.

    With an ``Idempotency-Key`` header, repeating the request returns the same run; the same key
    with a different scene is refused with 422. Files the scene names (``macro.mesh.path``,
    ``material.preparation.packing_file``) are uploads (``PUT /v1/files/{name}``) or files of the
    configured input folder, read now (a packing that is not one, a mesh without the faces the
    scene names: 422); the run takes its own copy of them.
    """
    new = run_create_from_body(
        await request.body(), request.headers.get("content-type", ""), idempotency_key, limits=settings.limits
    )
    files = resolve_scene_files(new.scene, settings.input_roots, uploads.max_file_bytes)
    await run_in_threadpool(check_scene_files, new.scene, files, settings.limits)  # reads a mesh: off the loop
    run, created = store.create(new)
    if created:
        copy_run_inputs(files, run.out_dir / "inputs")
        manager.submit(run.id)
    else:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = str(request.url_for("get_run", run_id=run.id).path)
    return run_public(run)


@router.get("", response_model=RunsPublic, responses=refusals())
def list_runs(
    store: StoreDep,
    state: RunState | None = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_SEQ)] = 0,
) -> RunsPublic:
    """Runs, newest first, optionally only those in ``state``."""
    runs, count = store.page(state, limit, offset)
    return RunsPublic(data=[run_public(r) for r in runs], count=count)


@router.get("/{run_id}", response_model=RunPublic, responses=refusals(404))
def get_run(run_id: RunId, store: StoreDep) -> RunPublic:
    """One run: state, latest step and load factor, progress, Newton iterations and time breakdown."""
    return run_public(store.get(run_id))


@router.post(
    "/{run_id}/cancel",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RunPublic,
    dependencies=[TokenGuard],
    responses=refusals(401, 404, 409, _409="The run has already finished."),
)
def cancel_run(run_id: RunId, manager: ManagerDep) -> RunPublic:
    """Cancel a run: at once if it waits, at the executor's next check if it runs."""
    return run_public(manager.cancel(run_id))


@router.post(
    "/{run_id}/resume",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RunPublic,
    dependencies=[TokenGuard],
    responses=refusals(401, 404, 409, _409="The run is neither interrupted nor failed for a retryable reason."),
)
def resume_run(run_id: RunId, manager: ManagerDep) -> RunPublic:
    """Queue an interrupted run again; the executor continues from what it left in the run's folder."""
    return run_public(manager.resume(run_id))


@router.get(
    "/{run_id}/events",
    response_class=StreamingResponse,
    responses={200: {"content": SSE_CONTENT, "description": "The run's events (SSE)."}, **refusals(404)},
)
def run_events(
    run_id: RunId,
    store: StoreDep,
    settings: SettingsDep,
    last_event_id: Annotated[
        str,
        Header(
            pattern=r"^[0-9]{0,19}$",
            description=("Resume after this event id (an SSE client sends the last id it saw)."),
        ),
    ] = "",
    after: Annotated[int | None, Query(ge=0, le=MAX_SEQ, description="Resume after this event id.")] = None,
) -> Response:
    """The run's events as Server-Sent Events, from the first one or after ``Last-Event-ID``."""
    store.get(run_id)
    after_seq = parse_last_event_id(last_event_id, after)
    return event_response(store, run_id, after_seq, settings.sse_poll_s, settings.sse_heartbeat_s)
