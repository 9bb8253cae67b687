"""ASGI middleware: a bound on request bodies (413) and the request counters of ``/metrics``."""

from __future__ import annotations

import json
import re
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .metrics import RequestCounters

__all__ = ["BodyLimitMiddleware", "RequestCountMiddleware"]


class _TooLarge(Exception):
    pass


async def _send_413(send: Send, limit: int) -> None:
    body = json.dumps({"detail": f"request body larger than {limit} bytes"}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())],
        }
    )
    await send({"type": "http.response.body", "body": body})


class BodyLimitMiddleware:
    """Answer 413 to a request whose body exceeds ``limit`` bytes.

    A declared ``Content-Length`` over the limit is refused before reading; a chunked body is
    counted as it arrives and refused once it passes the limit. ``prefixes`` gives other limits
    to paths that start with a prefix (the file uploads).
    """

    def __init__(self, app: ASGIApp, limit: int, prefixes: dict[str, int] | None = None):
        self.app = app
        self.default_limit = limit
        self.prefixes = dict(prefixes or {})

    def _limit(self, path: str) -> int:
        for prefix, limit in self.prefixes.items():
            if path.startswith(prefix):
                return limit
        return self.default_limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self._limit(scope.get("path", ""))
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _send_413(send, limit)
            return
        seen = 0
        started = False

        async def counted_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise _TooLarge
            return message

        async def tracked_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counted_receive, tracked_send)
        except _TooLarge:
            if not started:
                await _send_413(send, limit)


class RequestCountMiddleware:
    """Count each HTTP request by method, route template (not the raw path) and status code.

    Templates are the app's OpenAPI paths (``/v1/runs/{run_id}``); other paths (static files,
    unknown URLs) count as ``other``, so the number of label values stays bounded.
    """

    def __init__(self, app: ASGIApp, counters: RequestCounters):
        self.app = app
        self.counters = counters
        self._templates: list[tuple[re.Pattern[str], str]] | None = None

    def _template(self, scope: Scope) -> str:
        if self._templates is None:
            app = scope.get("app")
            paths = list(app.openapi()["paths"]) if app is not None and hasattr(app, "openapi") else []
            self._templates = [
                (re.compile("^" + re.sub(r"\\{[^/]+?\\}", "[^/]+", re.escape(p)) + "$"), p) for p in paths
            ]
        path = scope.get("path", "")
        for pattern, template in self._templates:
            if pattern.match(path):
                return template
        return "other"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status: dict[str, Any] = {"code": 500}

        async def tracked_send(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, tracked_send)
        finally:
            self.counters.add(scope["method"], self._template(scope), status["code"])
