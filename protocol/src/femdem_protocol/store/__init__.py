"""Snapshot stores: one interface (:class:`SnapshotStore`), a Redis and an embedded local backend.

Open one from a URL with :func:`open_store`:

* ``local:/path/to/dir`` (or ``local:///path``, ``file:///path``): :class:`LocalStore`
* ``redis://HOST:PORT/DB`` (``rediss://`` too): :class:`RedisStore`; query ``?strict=0`` only warns
  when noeviction / durable commits cannot be ensured.
"""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit, urlunsplit

from .base import (
    CommitError,
    Committed,
    DurabilityError,
    ImmutableKeyError,
    SnapshotNotFound,
    SnapshotStore,
    StoreError,
)

__all__ = [
    "open_store",
    "SnapshotStore",
    "Committed",
    "StoreError",
    "SnapshotNotFound",
    "ImmutableKeyError",
    "CommitError",
    "DurabilityError",
]


def open_store(url: str) -> SnapshotStore:
    """Open the snapshot store named by ``url`` (see the module docstring for the forms)."""
    if not isinstance(url, str) or not url:
        raise ValueError(f"store URL must be a non-empty str, got {url!r}")
    if url.startswith(("local:", "file:")):
        from .local_store import LocalStore

        path = url.split(":", 1)[1]
        if path.startswith("//"):
            path = path[2:]
        if not path:
            raise ValueError(f"store URL {url!r} names no directory (use local:/path/to/dir)")
        return LocalStore(path)
    if url.startswith(("redis://", "rediss://", "unix://")):
        from .redis_store import RedisStore

        parts = urlsplit(url)
        query = parse_qs(parts.query)
        strict = query.pop("strict", ["1"])[-1] not in ("0", "false", "no")
        rest = "&".join(f"{k}={v}" for k, vs in query.items() for v in vs)
        return RedisStore(urlunsplit(parts._replace(query=rest)), strict=strict)
    raise ValueError(f"unknown store URL scheme in {url!r}: use local:/path or redis://HOST:PORT/DB")
