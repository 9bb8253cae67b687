"""``/v1/runs/{id}/files`` and ``/archive.zip``: list and download a run's output files.

(The upload area, the input files scenes name, is :mod:`.files`: ``/v1/files``.) Which files are
served and how paths are checked: :mod:`femdem_macro.api.run_files`.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import FileResponse, StreamingResponse

from ..deps import StoreDep
from ..responses import refusals
from ..run_files import PATH_PATTERN, PATH_RULE, is_inline, list_run_files, media_type, resolve_run_file, zip_run_files
from ..schemas import RunFilePublic, RunFilesPublic

__all__ = ["router"]

router = APIRouter()

RunId = Annotated[str, Path(min_length=1, max_length=64, description="The run's id (from POST /v1/runs).")]
FilePath = Annotated[
    str,
    Path(
        max_length=1024,
        pattern=PATH_PATTERN,
        description=f"A path from the run's file list, e.g. 'figures/newton.png' or 'paraview/macro.pvd': {PATH_RULE}.",
    ),
]

_ANY_FILE = {
    "description": "The file's bytes, with its Content-Type (image/png, application/json, application/xml "
    "for ParaView's .vtu/.pvd, application/octet-stream for the rest).",
    "content": {
        "application/json": {"schema": {}},  # a JSON file: any JSON value
        **{
            t: {"schema": {"type": "string", "format": "binary"}}
            for t in ("application/octet-stream", "application/xml", "image/png")
        },
    },
}


def files_url(request: Request, run_id: str) -> str:
    """The path of the run's file list, ``/v1/runs/<id>/files`` (downloads are below it)."""
    return str(request.url_for("list_run_files_route", run_id=run_id).path)


@router.get("/{run_id}/files", response_model=RunFilesPublic, responses=refusals(404))
def list_run_files_route(run_id: RunId, request: Request, store: StoreDep) -> RunFilesPublic:
    """Every file of the run a client may download (figures, ParaView files, results.json,
    progress.json, manifest.json, ...), with its size, content type and URL; empty before the run
    starts. The snapshot store (``store/``), hidden files and symbolic links are not listed."""
    run = store.get(run_id)
    base = files_url(request, run.id)
    data = [RunFilePublic(**f, url=f"{base}/{f['path']}") for f in list_run_files(run.out_dir)]
    archive = str(request.url_for("run_archive", run_id=run.id).path)
    return RunFilesPublic(run_id=run.id, data=data, count=len(data), archive_url=archive)


@router.get(
    "/{run_id}/files/{path:path}",
    response_class=FileResponse,
    responses={
        200: _ANY_FILE,
        **refusals(
            404,
            _404="No such run, or no such file in its list (a link, a folder, the snapshot store 'store/').",
            _422="The path is absolute, has '.', '..', empty or hidden parts, or a backslash.",
        ),
    },
)
def get_run_file(run_id: RunId, path: FilePath, store: StoreDep) -> FileResponse:
    """One file of the run: a figure, a ParaView file (``.pvd``, ``.vtu``), ``results.json``, ...

    ParaView opens a downloaded ``.pvd`` with the ``.vtu`` files it names in the same folder: keep
    the folder layout (``archive.zip`` does).
    """
    run = store.get(run_id)
    target = resolve_run_file(run.out_dir, path)
    kind = media_type(target)
    return FileResponse(
        target,
        media_type=kind,
        filename=target.name,
        content_disposition_type="inline" if is_inline(kind) else "attachment",
    )


@router.get(
    "/{run_id}/archive.zip",
    response_class=StreamingResponse,
    responses={
        200: {"content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}}},
        **refusals(404),
    },
)
def run_archive(run_id: RunId, store: StoreDep) -> StreamingResponse:
    """The run's listed files as one zip, streamed as it is made (entries ``<id>/<path>``).

    Of a running run, the files as they are while the archive is made.
    """
    run = store.get(run_id)
    return StreamingResponse(
        zip_run_files(run.out_dir, run.id),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{run.id}.zip"'},
    )
