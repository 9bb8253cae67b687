"""What the API documents: its error bodies, the refusals each route may answer, the scene body schema.

Every refusal is ``{"detail": ...}``: a list of ``{"loc": "dotted.field", "msg": ...}`` for 422
(:class:`FieldErrorsPublic`), a sentence otherwise (:class:`ErrorPublic`). The OpenAPI document
declares exactly these, so a client generated from it (or schemathesis) sees what it gets.
"""

from __future__ import annotations

import re
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from .schemas import FieldErrorPublic

__all__ = [
    "ErrorPublic",
    "FieldErrorsPublic",
    "refusals",
    "SCENE_BODY",
    "SSE_CONTENT",
    "install_openapi",
    "documented_methods",
    "MAX_SEQ",
]

MAX_SEQ = 2**63 - 1
"""Largest sequence number or offset a query may give (SQLite's INTEGER range)."""


class ErrorPublic(BaseModel):
    """A refusal explained in one sentence."""

    detail: str


class FieldErrorsPublic(BaseModel):
    """A refusal of invalid input: one entry per failing field (``body`` for the body as a whole)."""

    detail: list[FieldErrorPublic]


_WHY = {
    401: "A valid bearer token is required.",
    404: "No such run (or no such result of it).",
    409: "The run is not in a state that allows this.",
    413: "The request body is larger than the configured limit.",
    415: "The body is neither JSON nor TOML.",
    422: "Invalid input; each entry names the field.",
    507: "The upload area is full.",
}


def refusals(*codes: int, **why: str) -> dict[int | str, dict[str, Any]]:
    """The ``responses=`` of a route that may answer these codes (422 is always included).

    ``why`` overrides a description, keyed ``_404="..."``.
    """
    out: dict[int | str, dict[str, Any]] = {}
    for code in sorted({422, *codes}):
        model = FieldErrorsPublic if code == 422 else ErrorPublic
        out[code] = {"model": model, "description": why.get(f"_{code}", _WHY[code])}
    return out


SCENE_BODY = {
    "description": "A scene as JSON (schema: the scene file's JSON Schema, `femdem schema`), or as TOML "
    "with Content-Type application/toml. Cross-field rules (e.g. d_min <= d_max) are "
    "checked too and answered with 422 naming the field.",
    "content": {
        "application/json": {"schema": {"$ref": "#/components/schemas/Scene"}},
        "application/toml": {"schema": {"type": "string", "description": "The scene file's text."}},
    },
    "required": True,
}


SSE_CONTENT = {
    "text/event-stream": {
        "schema": {
            "type": "object",
            "description": "One Server-Sent Event: id (sequence number), event (type), data (JSON).",
            "properties": {
                "id": {"type": "string"},
                "event": {"type": "string"},
                "data": {"type": "string"},
                "retry": {"type": "string"},
            },
        }
    }
}


def documented_methods(app: FastAPI, path: str) -> list[str]:
    """The methods the OpenAPI document gives for ``path`` (HEAD with GET), for a 405's ``Allow``."""
    cache = getattr(app.state, "path_methods", None)
    if cache is None:
        cache = []
        for template, item in app.openapi()["paths"].items():
            pattern = re.compile("^" + re.sub(r"\\{[^/]+?\\}", "[^/]+", re.escape(template)) + "$")
            methods = sorted(m.upper() for m in item if m in {"get", "put", "post", "delete", "patch"})
            cache.append((pattern, methods + (["HEAD"] if "GET" in methods else [])))
        app.state.path_methods = cache
    for pattern, methods in cache:
        if pattern.match(path):
            return methods
    return []


def _rewrite_refs(node: Any, prefix: str) -> Any:
    if isinstance(node, dict):
        return {k: _rewrite_refs(v, prefix) for k, v in node.items()}
    if isinstance(node, list):
        return [_rewrite_refs(v, prefix) for v in node]
    if isinstance(node, str) and node.startswith("#/$defs/"):
        return f"#/components/schemas/{prefix}{node.removeprefix('#/$defs/')}"
    return node


def scene_components() -> dict[str, Any]:
    """The scene file's JSON Schema as OpenAPI components: ``Scene`` and its parts ``Scene.<Part>``."""
    from femdem_protocol.scene import json_schema

    schema = _rewrite_refs(json_schema(), "Scene.")
    defs = schema.pop("$defs", {})
    return {"Scene": schema, **{f"Scene.{name}": part for name, part in defs.items()}}


def install_openapi(app: FastAPI) -> None:
    """Make ``app.openapi()`` include the scene schema the request body refers to."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            components = doc.setdefault("components", {}).setdefault("schemas", {})
            for name in ("HTTPValidationError", "ValidationError"):
                components.pop(name, None)  # every 422 is declared as FieldErrorsPublic instead
            components.update(scene_components())
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
