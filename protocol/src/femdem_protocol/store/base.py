"""The snapshot-store interface shared by the Redis and the embedded local store.

A store holds immutable RVE snapshots (bytes) under the keys of :mod:`femdem_protocol.keys`, plus
for every run the committed pointer of each Gauss point and the committed step. ``commit`` advances
all pointers of a run at once: a reader sees either the old or the new set, never a mix.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass, field

__all__ = [
    "StoreError",
    "SnapshotNotFound",
    "ImmutableKeyError",
    "CommitError",
    "DurabilityError",
    "Committed",
    "SnapshotStore",
]


class StoreError(RuntimeError):
    """Base of store errors."""


class SnapshotNotFound(StoreError, KeyError):
    """The requested key does not exist."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else "snapshot not found"


class ImmutableKeyError(StoreError):
    """``put`` of different bytes under an existing key."""


class CommitError(StoreError):
    """A commit was refused (missing snapshot, step going backwards)."""


class DurabilityError(StoreError):
    """The store could not confirm that a commit reached durable storage."""


@dataclass(frozen=True)
class Committed:
    """The committed state of one run: ``step`` (-1: nothing committed) and ``pointers`` gp -> key."""

    step: int = -1
    pointers: dict[int, str] = field(default_factory=dict)


class SnapshotStore(abc.ABC):
    """Key-value store of immutable snapshots with atomic per-run commit pointers."""

    #: URL this store was opened from (for passing on to workers)
    url: str = ""

    @abc.abstractmethod
    def put(self, key: str, data: bytes, *, ttl_s: float | None = None) -> None:
        """Store ``data`` under ``key``. Same bytes again is a no-op; different bytes raise
        :class:`ImmutableKeyError`. ``ttl_s``: expiry for trial keys (removed on commit); stores
        without expiry may ignore it. Never leaves a half-written value visible."""

    @abc.abstractmethod
    def get(self, key: str) -> bytes:
        """Bytes under ``key``; raise :class:`SnapshotNotFound` if absent."""

    @abc.abstractmethod
    def exists(self, key: str) -> bool:
        """Whether ``key`` holds a snapshot."""

    @abc.abstractmethod
    def delete(self, keys: list[str]) -> int:
        """Delete snapshot keys; return how many existed."""

    @abc.abstractmethod
    def keys(self, pattern: str) -> list[str]:
        """Snapshot keys matching the glob ``pattern`` (``*`` and ``?``)."""

    @abc.abstractmethod
    def commit(self, run: str, pointers: Mapping[int, str], step: int) -> None:
        """Atomically set the committed pointer of every Gauss point in ``pointers`` and the
        committed step of ``run``. Refused with :class:`CommitError` if a key is missing or
        ``step`` is lower than the committed one. Returns only once the commit is durable."""

    @abc.abstractmethod
    def get_committed(self, run: str) -> Committed:
        """The committed step and pointers of ``run`` (empty if never committed)."""

    @abc.abstractmethod
    def set_meta(self, run: str, meta: bytes) -> None:
        """Store the run metadata (an encoded map; overwritable)."""

    @abc.abstractmethod
    def get_meta(self, run: str) -> bytes | None:
        """The run metadata, or ``None``."""

    @abc.abstractmethod
    def delete_run(self, run: str) -> int:
        """Remove every snapshot, pointer and the metadata of a finished run; return #snapshots."""

    def close(self) -> None:  # noqa: B027  an optional hook: the no-op suits a store without connections
        """Release connections."""

    # --- generic helpers built on the primitives --------------------------------------------------

    def delete_prefix(self, prefix: str) -> int:
        """Delete every snapshot key starting with ``prefix``; return how many existed."""
        if not prefix:
            raise ValueError("delete_prefix: refusing an empty prefix (it would delete everything)")
        escaped = "".join(f"[{c}]" if c in "*?[" else c for c in prefix)
        doomed = self.keys(escaped + "*")
        return self.delete(doomed) if doomed else 0

    def collect_trials(self, run: str, step: int) -> int:
        """Delete the trial snapshots of ``step`` (all Gauss points) that are not committed, once
        ``step`` is committed. Returns the number deleted."""
        from ..keys import step_pattern

        committed = self.get_committed(run)
        if committed.step < step:
            raise CommitError(
                f"run {run!r}: step {step} is not committed (committed step "
                f"{committed.step}); its trials may still be needed"
            )
        keep = set(committed.pointers.values())
        doomed = [k for k in self.keys(step_pattern(run, step)) if k not in keep]
        return self.delete(doomed) if doomed else 0

    def verify(self, run: str | None = None) -> dict[str, list[str]]:
        """Check that every committed pointer (of ``run``, or of every run) names an existing
        snapshot. Returns ``{run: [missing keys]}`` for runs with missing snapshots (empty: OK)."""
        runs = [run] if run is not None else self.runs()
        missing: dict[str, list[str]] = {}
        for r in runs:
            absent = [k for k in self.get_committed(r).pointers.values() if not self.exists(k)]
            if absent:
                missing[r] = absent
        return missing

    @abc.abstractmethod
    def runs(self) -> list[str]:
        """Ids of runs that have committed pointers."""

    def __enter__(self) -> SnapshotStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
