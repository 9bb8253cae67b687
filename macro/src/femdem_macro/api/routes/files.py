"""``/v1/files``: upload, list and delete the mesh and packing files that scenes name."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request, Response, status

from ..deps import TokenGuard, UploadsDep
from ..responses import refusals
from ..uploads import NAME_PATTERN, FilePublic, FilesPublic

__all__ = ["router"]

router = APIRouter()

FileName = Annotated[
    str, Path(pattern=NAME_PATTERN, max_length=128, description="Letters, digits and '._+-', not starting with '.'.")
]

_FILE_BODY = {
    "description": "The file's bytes (a Gmsh/meshio mesh, or a CSV packing `x,y,r` with a `# cell:` line).",
    "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary", "minLength": 1}}},
    "required": True,
}


@router.put(
    "/{name}",
    response_model=FilePublic,
    dependencies=[TokenGuard],
    openapi_extra={"requestBody": _FILE_BODY},
    responses={201: {"model": FilePublic, "description": "A new file."}, **refusals(401, 413, 507)},
)
async def put_file(name: FileName, request: Request, response: Response, uploads: UploadsDep) -> FilePublic:
    """Store (or replace) an input file; a scene then names it, e.g. ``packing_file = "NAME"``.

    Runs already submitted keep the copy they took; the limits are ``max_input_file_bytes`` per
    file and ``max_upload_total_bytes`` for the area.
    """
    public, created = await uploads.put(name, request.stream())
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return public


@router.get("", response_model=FilesPublic)
def list_files(uploads: UploadsDep) -> FilesPublic:
    """Every uploaded file with its size and SHA-256."""
    return uploads.list()


@router.get("/{name}", response_model=FilePublic, responses=refusals(404, _404="No uploaded file of this name."))
def get_file(name: FileName, uploads: UploadsDep) -> FilePublic:
    """One uploaded file's size and SHA-256."""
    return uploads.get(name)


@router.delete(
    "/{name}",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=[TokenGuard],
    response_class=Response,
    responses=refusals(401, 404, _404="No uploaded file of this name."),
)
def delete_file(name: FileName, uploads: UploadsDep) -> Response:
    """Remove an uploaded file (runs that named it keep their copies)."""
    uploads.delete(name)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
