"""Server-Sent Events of a run, read from the event table so they resume after any restart."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator

from starlette.requests import Request

from .responses import MAX_SEQ
from .run_store import RunStore, StoredEvent
from .schemas import TERMINAL_STATES

__all__ = ["format_event", "parse_last_event_id", "event_stream"]


def format_event(event: StoredEvent) -> str:
    """One SSE frame: ``id`` is the per-run sequence number, ``event`` the event type."""
    return f"id: {event.seq}\nevent: {event.type}\ndata: {json.dumps(event.data, separators=(',', ':'))}\n\n"


def parse_last_event_id(header: str | None, query: int | None) -> int:
    """The sequence number to resume after: the ``Last-Event-ID`` header, else the query, else 0.

    Only ASCII digits count (``str.isdigit`` also accepts '²'); values are clamped to
    [0, 2^63 - 1], SQLite's integer range (an id beyond every event resumes after all of them).
    """
    text = (header or "").strip()
    if text and text.isascii() and text.isdigit():
        return min(int(text[:20]), MAX_SEQ)
    return min(max(query or 0, 0), MAX_SEQ)


async def event_stream(
    request: Request, store: RunStore, run_id: str, after: int, poll_s: float, heartbeat_s: float
) -> AsyncIterator[str]:
    """Yield the run's events after ``after``, then new ones as they are stored.

    Ends once the run is finished and every event was sent, or when the client goes away; a
    comment line is sent every ``heartbeat_s`` seconds of silence to keep proxies from closing.
    """
    yield "retry: 2000\n\n"
    last_sent = time.monotonic()
    while True:
        events = store.events_after(run_id, after)
        for event in events:
            after = event.seq
            yield format_event(event)
            last_sent = time.monotonic()
        if events:
            continue
        if store.get(run_id).state in TERMINAL_STATES and not store.events_after(run_id, after, limit=1):
            return
        if await request.is_disconnected():
            return
        if time.monotonic() - last_sent > heartbeat_s:
            yield ": keep-alive\n\n"
            last_sent = time.monotonic()
        await asyncio.sleep(poll_s)
