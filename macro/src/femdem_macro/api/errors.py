"""Exception handlers: every refusal is ``{"detail": ...}`` naming what was wrong."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from femdem_protocol.scene import SceneError

from .responses import documented_methods
from .run_files import PATH_RULE, BadRunPath, NoRunFile
from .run_manager import StateConflict
from .run_store import IdempotencyConflict, RunNotFound
from .scene_input import UnsupportedMediaType
from .uploads import FileTooLarge, NoSuchFile, UploadAreaFull

__all__ = ["install_error_handlers", "field_errors"]


def field_errors(exc: SceneError) -> list[dict[str, str]]:
    """``[{"loc": "material.contact.friction_deg", "msg": "must be in [0, 90), got 95"}, ...]``."""
    return [{"loc": e.path or "body", "msg": e.message} for e in exc.errors]


def _loc(parts: tuple | list) -> str:
    return ".".join(str(p) for p in parts)


async def _scene_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, SceneError)
    return JSONResponse({"detail": field_errors(exc)}, status_code=422)


async def _validation_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    detail = [{"loc": _loc(e.get("loc", ())), "msg": _msg(e)} for e in exc.errors()]
    return JSONResponse({"detail": detail}, status_code=422)


def _msg(error: dict) -> str:
    """The error's message; a run file's path that fails its pattern is told the rule instead."""
    if error.get("type") == "string_pattern_mismatch" and tuple(error.get("loc", ())) == ("path", "path"):
        return f"must be {PATH_RULE}"
    return str(error.get("msg", ""))


async def _not_found(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": f"no run with id {exc.args[0]!r}"}, status_code=404)


async def _conflict(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, status_code=409)


async def _idempotency(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": [{"loc": "header.Idempotency-Key", "msg": str(exc)}]}, status_code=422)


async def _media_type(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, status_code=415)


async def _no_file(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": f"no uploaded file named {exc.args[0]!r}"}, status_code=404)


async def _file_too_large(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, status_code=413)


async def _area_full(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, status_code=507)


async def _bad_run_path(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": [{"loc": "path.path", "msg": str(exc)}]}, status_code=422)


async def _no_run_file(_: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": f"the run has no downloadable file {exc.args[0]!r}"}, status_code=404)


async def _http_error(request: Request, exc: Exception) -> Response:
    """FastAPI's handler, except that a 405 lists every method of the path in ``Allow``.

    (Starlette lists only those of the first route that matched the path.)
    """
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code == 405:
        allowed = documented_methods(request.app, request.url.path)
        if allowed:
            return JSONResponse(
                {"detail": exc.detail}, status_code=405, headers={**(exc.headers or {}), "Allow": ", ".join(allowed)}
            )
    return await http_exception_handler(request, exc)


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(SceneError, _scene_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(RunNotFound, _not_found)
    app.add_exception_handler(StateConflict, _conflict)
    app.add_exception_handler(IdempotencyConflict, _idempotency)
    app.add_exception_handler(UnsupportedMediaType, _media_type)
    app.add_exception_handler(NoSuchFile, _no_file)
    app.add_exception_handler(FileTooLarge, _file_too_large)
    app.add_exception_handler(UploadAreaFull, _area_full)
    app.add_exception_handler(BadRunPath, _bad_run_path)
    app.add_exception_handler(NoRunFile, _no_run_file)
