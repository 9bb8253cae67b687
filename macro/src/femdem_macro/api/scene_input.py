"""Turning a request body (JSON or TOML) into a validated scene, or field-by-field reasons why not."""

from __future__ import annotations

import json
import tomllib
from typing import Any

from femdem_protocol.scene import FieldError, SceneError, parse_scene, scene_hash, scene_to_dict

from .schemas import RunCreate

__all__ = ["TOML_TYPES", "JSON_TYPES", "UnsupportedMediaType", "run_create_from_body"]

TOML_TYPES = frozenset({"application/toml", "text/toml", "application/x-toml", "text/x-toml"})
JSON_TYPES = frozenset({"application/json", ""})


class UnsupportedMediaType(ValueError):
    """The body is neither JSON nor TOML."""


def _decode(body: bytes, content_type: str) -> Any:
    media = content_type.split(";", 1)[0].strip().lower()
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError([FieldError("body", f"not UTF-8 text: {exc.reason} at byte {exc.start}")]) from None
    if media in TOML_TYPES:
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError([FieldError("body", f"not valid TOML: {exc}")]) from None
    if media in JSON_TYPES or media.endswith("+json"):
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneError([FieldError("body", f"not valid JSON: {exc}")]) from None
    raise UnsupportedMediaType(f"Content-Type {media!r} is not accepted: send application/json or application/toml")


def run_create_from_body(body: bytes, content_type: str, idempotency_key: str | None) -> RunCreate:
    """Validate a scene sent as a request body.

    Raises
    ------
    SceneError
        With one :class:`FieldError` per failing field (the body itself is field ``body``).
    UnsupportedMediaType
        For a Content-Type other than JSON or TOML.
    """
    if not body.strip():
        raise SceneError([FieldError("body", "a scene is required (JSON or TOML)")])
    data = _decode(body, content_type)
    scene = parse_scene(data, source="request body")
    try:
        json.dumps(data, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise SceneError([FieldError("body", f"the scene must be plain JSON data: {exc}")]) from None
    # The scene is kept as submitted and validated again when it executes; its hash is that of
    # the resolved scene, so equivalent spellings of one scene are the same for idempotency.
    return RunCreate(scene=data, scene_hash=scene_hash(scene), name=str(scene_to_dict(scene).get("name") or ""),
                     idempotency_key=idempotency_key)
