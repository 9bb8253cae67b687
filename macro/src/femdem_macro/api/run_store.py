"""Runs and their events persisted in SQLite (WAL): nothing a client was told is lost on a restart.

Two tables: ``runs`` (one row per run: state, resolved scene JSON, timestamps, idempotency key,
the latest step and event) and ``events`` (every event of every run, keyed by ``(run_id, seq)``;
``seq`` is the SSE event id). Each change is one transaction, so a crash never leaves a run
half-written: an event and the run row it updates are committed together.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import sqlite3
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from femdem_protocol.plain import json_default

from .schemas import TERMINAL_STATES, RunCreate, RunState

__all__ = ["RunRecord", "StoredEvent", "RunStore", "IdempotencyConflict", "RunNotFound", "COST_KEYS"]

SCHEMA_VERSION = 1
COST_KEYS = ("dem_s", "transport_s", "store_s", "fe_s", "idle_s")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id               TEXT PRIMARY KEY,
    created_order    INTEGER NOT NULL,
    name             TEXT NOT NULL,
    state            TEXT NOT NULL,
    scene_json       TEXT NOT NULL,
    scene_hash       TEXT NOT NULL,
    idempotency_key  TEXT UNIQUE,
    out_dir          TEXT NOT NULL,
    created_at       TEXT NOT NULL,
    started_at       TEXT,
    finished_at      TEXT,
    attempts         INTEGER NOT NULL DEFAULT 0,
    last_event_seq   INTEGER NOT NULL DEFAULT 0,
    last_step_json   TEXT,
    cost_json        TEXT NOT NULL DEFAULT '{}',
    summary_json     TEXT,
    error            TEXT
);
CREATE INDEX IF NOT EXISTS runs_by_state ON runs (state);
CREATE TABLE IF NOT EXISTS events (
    run_id      TEXT NOT NULL REFERENCES runs (id),
    seq         INTEGER NOT NULL,
    type        TEXT NOT NULL,
    data_json   TEXT NOT NULL,
    created_at  TEXT NOT NULL,
    PRIMARY KEY (run_id, seq)
);
"""


class RunNotFound(KeyError):
    """No run has this id."""


class IdempotencyConflict(ValueError):
    """An idempotency key already names a run made from a different scene."""

    def __init__(self, key: str, run_id: str):
        self.key = key
        self.run_id = run_id
        super().__init__(f"Idempotency-Key {key!r} was already used for run {run_id} with a different scene")


@dataclass(frozen=True)
class StoredEvent:
    """One persisted event: ``seq`` is its per-run sequence number (the SSE id)."""

    run_id: str
    seq: int
    type: str
    data: dict[str, Any]


@dataclass(frozen=True)
class RunRecord:
    """One row of ``runs``, decoded."""

    id: str
    name: str
    state: RunState
    scene: dict[str, Any]
    scene_hash: str
    idempotency_key: str | None
    out_dir: Path
    created_at: str
    started_at: str | None
    finished_at: str | None
    attempts: int
    last_event_seq: int
    last_step: dict[str, Any] | None
    cost: dict[str, float]
    summary: dict[str, Any] | None
    error: str | None


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _finite(obj: Any) -> Any:
    """``obj`` with NaN and ±inf replaced by ``None`` (strict JSON has no such numbers)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _finite(obj.tolist())
    return obj


def _dumps(obj: Any) -> str:
    return json.dumps(_finite(obj), separators=(",", ":"), default=json_default, allow_nan=False)


def _record(row: sqlite3.Row) -> RunRecord:
    return RunRecord(
        id=row["id"],
        name=row["name"],
        state=RunState(row["state"]),
        scene=json.loads(row["scene_json"]),
        scene_hash=row["scene_hash"],
        idempotency_key=row["idempotency_key"],
        out_dir=Path(row["out_dir"]),
        created_at=row["created_at"],
        started_at=row["started_at"],
        finished_at=row["finished_at"],
        attempts=row["attempts"],
        last_event_seq=row["last_event_seq"],
        last_step=json.loads(row["last_step_json"]) if row["last_step_json"] else None,
        cost=json.loads(row["cost_json"]),
        summary=json.loads(row["summary_json"]) if row["summary_json"] else None,
        error=row["error"],
    )


class RunStore:
    """SQLite-backed run and event storage, safe to share between threads.

    Parameters
    ----------
    db_path : Path
        The database file (created with its folder).
    runs_dir : Path
        Parent of the runs' output folders (``runs_dir / <run id>``).
    """

    def __init__(self, db_path: Path, runs_dir: Path):
        self.db_path = Path(db_path)
        self.runs_dir = Path(runs_dir)
        self.db_path.parent.mkdir(parents=True, exist_ok=True)
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._conn = sqlite3.connect(self.db_path, check_same_thread=False, isolation_level=None, timeout=30.0)
        self._conn.row_factory = sqlite3.Row
        self._conn.execute("PRAGMA journal_mode=WAL")
        self._conn.execute("PRAGMA synchronous=NORMAL")
        self._conn.execute("PRAGMA foreign_keys=ON")
        with self._transaction() as cur:
            version = cur.execute("PRAGMA user_version").fetchone()[0]
            if version not in (0, SCHEMA_VERSION):
                raise RuntimeError(f"{self.db_path}: run database schema {version}, this API knows {SCHEMA_VERSION}")
            for statement in filter(str.strip, _SCHEMA.split(";")):
                cur.execute(statement)
            cur.execute(f"PRAGMA user_version={SCHEMA_VERSION}")

    # --- plumbing ----------------------------------------------------------------------------------

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Cursor]:
        """One atomic write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error)."""
        with self._lock:
            cur = self._conn.cursor()
            cur.execute("BEGIN IMMEDIATE")
            try:
                yield cur
            except BaseException:
                cur.execute("ROLLBACK")
                raise
            cur.execute("COMMIT")

    def _read(self, sql: str, params: tuple[Any, ...] = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._conn.execute(sql, params).fetchall()

    def close(self) -> None:
        """Close the database connection."""
        with self._lock:
            self._conn.close()

    # --- runs --------------------------------------------------------------------------------------

    def create(self, new: RunCreate) -> tuple[RunRecord, bool]:
        """Insert a queued run, or return the run its idempotency key already names.

        Returns
        -------
        (run, created) : the run and whether it is new.

        Raises
        ------
        IdempotencyConflict
            If the key names a run made from a different scene.
        """
        with self._transaction() as cur:
            if new.idempotency_key is not None:
                row = cur.execute("SELECT * FROM runs WHERE idempotency_key = ?", (new.idempotency_key,)).fetchone()
                if row is not None:
                    if row["scene_hash"] != new.scene_hash:
                        raise IdempotencyConflict(new.idempotency_key, row["id"])
                    return _record(row), False
            run_id = uuid.uuid4().hex[:16]
            order = cur.execute("SELECT COALESCE(MAX(created_order), 0) + 1 FROM runs").fetchone()[0]
            cur.execute(
                "INSERT INTO runs (id, created_order, name, state, scene_json, scene_hash, idempotency_key,"
                " out_dir, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    run_id,
                    order,
                    new.name,
                    RunState.QUEUED.value,
                    _dumps(new.scene),
                    new.scene_hash,
                    new.idempotency_key,
                    str(self.runs_dir / run_id),
                    _now(),
                ),
            )
            self._append(cur, run_id, {"type": "state", "state": RunState.QUEUED.value})
            row = cur.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        return _record(row), True

    def get(self, run_id: str) -> RunRecord:
        """The run with this id; raises :class:`RunNotFound`."""
        rows = self._read("SELECT * FROM runs WHERE id = ?", (run_id,))
        if not rows:
            raise RunNotFound(run_id)
        return _record(rows[0])

    def page(self, state: RunState | None = None, limit: int = 100, offset: int = 0) -> tuple[list[RunRecord], int]:
        """A page of runs, newest first, and the number of runs matching ``state``."""
        where, params = ("WHERE state = ?", (state.value,)) if state else ("", ())
        rows = self._read(
            f"SELECT * FROM runs {where} ORDER BY created_order DESC LIMIT ? OFFSET ?", (*params, limit, offset)
        )
        count = self._read(f"SELECT COUNT(*) FROM runs {where}", params)[0][0]
        return [_record(r) for r in rows], count

    def ids_in_state(self, state: RunState) -> list[str]:
        """Ids of the runs in ``state``, oldest first."""
        return [
            r["id"] for r in self._read("SELECT id FROM runs WHERE state = ? ORDER BY created_order", (state.value,))
        ]

    def count_by_state(self) -> dict[str, int]:
        """Number of runs in each state (every state present, zero included)."""
        counts = {s.value: 0 for s in RunState}
        for row in self._read("SELECT state, COUNT(*) AS n FROM runs GROUP BY state"):
            counts[row["state"]] = row["n"]
        return counts

    def set_state(
        self,
        run_id: str,
        state: RunState,
        *,
        expect: set[RunState] | None = None,
        error: str | None = None,
        summary: dict[str, Any] | None = None,
        reason: str | None = None,
    ) -> bool:
        """Move a run to ``state`` and record a ``state`` event, atomically.

        With ``expect``, the move happens only from one of those states; returns whether it happened.
        Entering ``running`` stamps ``started_at`` (first time) and counts an attempt; a terminal
        state stamps ``finished_at``. ``reason`` (why a run ``stopped``) goes into the event; the
        stored run keeps it in its summary.
        """
        with self._transaction() as cur:
            row = cur.execute("SELECT state FROM runs WHERE id = ?", (run_id,)).fetchone()
            if row is None:
                raise RunNotFound(run_id)
            if expect is not None and RunState(row["state"]) not in expect:
                return False
            now = _now()
            sets = ["state = ?"]
            params: list[Any] = [state.value]
            if state is RunState.RUNNING:
                sets += [
                    "started_at = COALESCE(started_at, ?)",
                    "attempts = attempts + 1",
                    "finished_at = NULL",
                    "error = NULL",
                ]
                params.append(now)
            if state in TERMINAL_STATES:
                sets.append("finished_at = ?")
                params.append(now)
            if error is not None:
                sets.append("error = ?")
                params.append(error)
            if summary is not None:
                sets.append("summary_json = ?")
                params.append(_dumps(summary))
            cur.execute(f"UPDATE runs SET {', '.join(sets)} WHERE id = ?", (*params, run_id))
            event: dict[str, Any] = {"type": "state", "state": state.value}
            if error is not None:
                event["error"] = error
            if reason is not None:
                event["reason"] = reason
            self._append(cur, run_id, event)
        return True

    def interrupt_running(self) -> list[str]:
        """At start-up: every run left ``running`` by a dead process becomes ``interrupted``."""
        ids = self.ids_in_state(RunState.RUNNING)
        for run_id in ids:
            self.set_state(
                run_id,
                RunState.INTERRUPTED,
                expect={RunState.RUNNING},
                error="the API process stopped while the run was executing",
            )
        return ids

    # --- events ------------------------------------------------------------------------------------

    def _append(self, cur: sqlite3.Cursor, run_id: str, event: dict[str, Any]) -> int:
        seq = cur.execute("SELECT last_event_seq + 1 FROM runs WHERE id = ?", (run_id,)).fetchone()[0]
        kind = str(event.get("type", "log"))
        cur.execute(
            "INSERT INTO events (run_id, seq, type, data_json, created_at) VALUES (?, ?, ?, ?, ?)",
            (run_id, seq, kind, _dumps(event), _now()),
        )
        cur.execute("UPDATE runs SET last_event_seq = ? WHERE id = ?", (seq, run_id))
        if kind == "step":
            cost = json.loads(cur.execute("SELECT cost_json FROM runs WHERE id = ?", (run_id,)).fetchone()[0])
            for key in COST_KEYS:
                cost[key] = float(cost.get(key, 0.0)) + float((event.get("cost") or {}).get(key, 0.0) or 0.0)
            cur.execute(
                "UPDATE runs SET last_step_json = ?, cost_json = ? WHERE id = ?", (_dumps(event), _dumps(cost), run_id)
            )
        return seq

    def append_event(self, run_id: str, event: dict[str, Any]) -> int:
        """Persist one executor event; returns its sequence number.

        A ``step`` event also becomes the run's latest step, and its ``cost`` (seconds of this
        step by category) is added to the run's totals, in the same transaction.
        """
        with self._transaction() as cur:
            return self._append(cur, run_id, dict(event))

    def events_after(self, run_id: str, seq: int, limit: int = 1000) -> list[StoredEvent]:
        """The run's events with a sequence number above ``seq``, in order."""
        rows = self._read(
            "SELECT * FROM events WHERE run_id = ? AND seq > ? ORDER BY seq LIMIT ?", (run_id, seq, limit)
        )
        return [StoredEvent(r["run_id"], r["seq"], r["type"], json.loads(r["data_json"])) for r in rows]

    def step_events(self, run_id: str) -> Iterator[dict[str, Any]]:
        """The run's ``step`` events in order, read from the database in pages."""
        last = 0
        while True:
            rows = self._read(
                "SELECT seq, data_json FROM events WHERE run_id = ? AND type = 'step' AND seq > ?"
                " ORDER BY seq LIMIT 500",
                (run_id, last),
            )
            if not rows:
                return
            for r in rows:
                yield json.loads(r["data_json"])
            last = rows[-1]["seq"]
