"""Turning a request body (JSON or TOML) into a validated scene, or field-by-field reasons why not."""

from __future__ import annotations

import json
import logging
import tomllib
from typing import Any

from femdem_protocol.scene import (
    FieldError,
    SceneError,
    SceneLimits,
    estimate_memory,
    parse_scene,
    scene_hash,
    scene_to_dict,
)

from .schemas import RunCreate

__all__ = ["TOML_TYPES", "JSON_TYPES", "UnsupportedMediaType", "run_create_from_body", "check_memory"]

TOML_TYPES = frozenset({"application/toml", "text/toml", "application/x-toml", "text/x-toml"})
log = logging.getLogger(__name__)

JSON_TYPES = frozenset({"application/json", ""})


class UnsupportedMediaType(ValueError):
    """The body is neither JSON nor TOML."""


MAX_DEPTH = 32
"""Deepest nesting of tables and arrays accepted in a scene body (a real scene nests about 5 deep)."""


def _depth(data: Any) -> int:
    """Nesting depth of parsed data (iterative: no recursion on hostile input)."""
    deepest = 0
    stack = [(data, 0)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict):
            node = list(node.values())
        if isinstance(node, list):
            deepest = max(deepest, level + 1)
            if level + 1 <= MAX_DEPTH:
                stack.extend((v, level + 1) for v in node)
    return deepest


def _too_deep() -> SceneError:
    return SceneError([FieldError("body", f"nested deeper than {MAX_DEPTH} levels of tables or arrays")])


def _parse(text: str, kind: str, loads: Any) -> Any:
    try:
        return loads(text)
    except RecursionError:
        raise _too_deep() from None
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        if isinstance(exc, (json.JSONDecodeError, tomllib.TOMLDecodeError)):
            raise SceneError([FieldError("body", f"not valid {kind}: {exc}")]) from None
        # int("9" * 5000) refuses integers of more than sys.get_int_max_str_digits() digits
        raise SceneError([FieldError("body", f"not valid {kind}: a number has too many digits")]) from None


def _decode(body: bytes, content_type: str) -> Any:
    media = content_type.split(";", 1)[0].strip().lower()
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError([FieldError("body", f"not UTF-8 text: {exc.reason} at byte {exc.start}")]) from None
    if media in TOML_TYPES:
        data = _parse(text, "TOML", tomllib.loads)
    elif media in JSON_TYPES or media.endswith("+json"):
        data = _parse(text, "JSON", json.loads)
    else:
        raise UnsupportedMediaType(f"Content-Type {media!r} is not accepted: send application/json or application/toml")
    if _depth(data) > MAX_DEPTH:
        raise _too_deep()
    return data


def run_create_from_body(
    body: bytes, content_type: str, idempotency_key: str | None, limits: SceneLimits | None = None
) -> RunCreate:
    """Validate a scene sent as a request body, within ``limits`` (the deployment's; default:
    ``SceneLimits.from_env()``), and refuse a run whose estimated memory exceeds
    ``limits.max_run_memory_bytes`` (naming the field that dominates the estimate).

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
    try:
        scene = parse_scene(data, source="request body", strict=True, limits=limits)
        check_memory(scene, limits if limits is not None else SceneLimits.from_env())
    except SceneError:
        raise
    except Exception as exc:  # a validator that trips over odd input is a bug, but the client sent bad input
        log.exception("scene validation raised %s instead of a field error", type(exc).__name__)
        raise SceneError(
            [FieldError("body", f"the scene cannot be validated ({type(exc).__name__}); check the types of its fields")]
        ) from None
    try:
        json.dumps(data, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise SceneError([FieldError("body", f"the scene must be plain JSON data: {exc}")]) from None
    # The scene is kept as submitted and validated again when it executes; its hash is that of
    # the resolved scene, so equivalent spellings of one scene are the same for idempotency.
    return RunCreate(
        scene=data,
        scene_hash=scene_hash(scene),
        name=str(scene_to_dict(scene).get("name") or ""),
        idempotency_key=idempotency_key,
    )


def check_memory(scene: Any, limits: SceneLimits) -> None:
    """Refuse (SceneError naming the field) a scene whose run would not fit ``max_run_memory_bytes``."""
    est = estimate_memory(scene)
    if est.bytes > limits.max_run_memory_bytes:
        raise SceneError(
            [
                FieldError(
                    est.field,
                    f"the run would need about {est.bytes / 2**20:.0f} MiB "
                    f"({est.detail}), more than this deployment's "
                    f"max_run_memory_bytes = {limits.max_run_memory_bytes / 2**20:.0f} MiB",
                )
            ]
        )
