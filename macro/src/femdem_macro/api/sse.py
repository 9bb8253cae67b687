"""Server-Sent Events of a run, read from the event table so they resume after any restart.

The stream is an ``sse-starlette`` :class:`~sse_starlette.EventSourceResponse`: it frames the
events, sends a ``: keep-alive`` comment every ``heartbeat_s`` seconds (so proxies keep the
connection open), and ends the generator when the client goes away or the server shuts down.
This module only says which events to send: those after ``Last-Event-ID``, then new ones as the
run stores them, until the run is finished.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator

from sse_starlette import EventSourceResponse, ServerSentEvent

from .responses import MAX_SEQ
from .run_store import RunStore, StoredEvent
from .schemas import TERMINAL_STATES

__all__ = ["format_event", "parse_last_event_id", "event_stream", "event_response", "RETRY_MS"]

RETRY_MS = 2000
"""How long an ``EventSource`` waits before it reconnects [ms] (the stream's first frame)."""


def format_event(event: StoredEvent) -> ServerSentEvent:
    """One SSE frame: ``id`` is the per-run sequence number, ``event`` the event type, ``data``
    the event as compact JSON."""
    return ServerSentEvent(json.dumps(event.data, separators=(",", ":")), id=str(event.seq), event=event.type, sep="\n")


def parse_last_event_id(header: str | None, query: int | None) -> int:
    """The sequence number to resume after: the ``Last-Event-ID`` header, else the query, else 0.

    Only ASCII digits count (``str.isdigit`` also accepts '²'); values are clamped to
    [0, 2^63 - 1], SQLite's integer range (an id beyond every event resumes after all of them).
    """
    text = (header or "").strip()
    if text and text.isascii() and text.isdigit():
        return min(int(text[:20]), MAX_SEQ)
    return min(max(query or 0, 0), MAX_SEQ)


async def event_stream(store: RunStore, run_id: str, after: int, poll_s: float) -> AsyncIterator[ServerSentEvent]:
    """Yield the run's events after ``after``, then new ones as they are stored (polled every
    ``poll_s`` seconds); end once the run is finished and every event was sent."""
    yield ServerSentEvent(retry=RETRY_MS, sep="\n")
    while True:
        events = store.events_after(run_id, after)
        for event in events:
            after = event.seq
            yield format_event(event)
        if events:
            continue
        if store.get(run_id).state in TERMINAL_STATES and not store.events_after(run_id, after, limit=1):
            return
        await asyncio.sleep(poll_s)


def event_response(store: RunStore, run_id: str, after: int, poll_s: float, heartbeat_s: float) -> EventSourceResponse:
    """The ``text/event-stream`` response of :func:`event_stream` (``Cache-Control: no-store``,
    ``X-Accel-Buffering: no`` for nginx), with a keep-alive comment every ``heartbeat_s`` s."""
    return EventSourceResponse(
        event_stream(store, run_id, after, poll_s),
        ping=heartbeat_s,
        ping_message_factory=lambda: ServerSentEvent(comment="keep-alive", sep="\n"),
        sep="\n",
    )
