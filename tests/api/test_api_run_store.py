"""The SQLite run store: atomic changes, idempotency, state moves, restart recovery."""

from __future__ import annotations

import sqlite3

import pytest

from femdem_macro.api.run_store import IdempotencyConflict, RunNotFound, RunStore
from femdem_macro.api.schemas import RunCreate, RunState


def new(key: str | None = None, scene_hash: str = "h1") -> RunCreate:
    return RunCreate(scene={"kind": "two-scale"}, scene_hash=scene_hash, name="s", idempotency_key=key)


@pytest.fixture
def store(tmp_path) -> RunStore:
    return RunStore(tmp_path / "runs.sqlite3", tmp_path / "runs")


def test_database_is_in_wal_mode(store, tmp_path) -> None:
    conn = sqlite3.connect(tmp_path / "runs.sqlite3")
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_create_records_a_queued_state_event(store) -> None:
    run, created = store.create(new())
    assert created and run.state is RunState.QUEUED and run.last_event_seq == 1
    assert [e.data for e in store.events_after(run.id, 0)] == [{"type": "state", "state": "queued"}]
    assert run.out_dir == store.runs_dir / run.id


def test_idempotency_key(store) -> None:
    a, _ = store.create(new("k"))
    b, created = store.create(new("k"))
    assert b.id == a.id and not created
    with pytest.raises(IdempotencyConflict):
        store.create(new("k", scene_hash="other"))
    assert store.page()[1] == 1


def test_step_events_update_the_run_and_sum_the_cost(store) -> None:
    run, _ = store.create(new())
    for k in (1, 2):
        store.append_event(run.id, {"type": "step", "step": k, "load_factor": k / 2,
                                    "cost": {"dem_s": 1.5, "fe_s": 0.25}})
    got = store.get(run.id)
    assert got.last_step["step"] == 2 and got.cost["dem_s"] == 3.0 and got.cost["fe_s"] == 0.5
    assert got.last_event_seq == 3 and [e["step"] for e in store.step_events(run.id)] == [1, 2]


def test_non_finite_numbers_become_null(store) -> None:
    run, _ = store.create(new())
    store.append_event(run.id, {"type": "step", "step": 1, "deviatoric_stress": float("nan")})
    assert store.get(run.id).last_step["deviatoric_stress"] is None


def test_a_failed_write_leaves_nothing_behind(store) -> None:
    run, _ = store.create(new())
    with pytest.raises(TypeError):
        store.append_event(run.id, {"type": "step", "step": 1, "bad": object()})
    assert store.get(run.id).last_event_seq == 1 and len(store.events_after(run.id, 0)) == 1


def test_state_moves_with_expectations(store) -> None:
    run, _ = store.create(new())
    assert not store.set_state(run.id, RunState.CANCELLED, expect={RunState.RUNNING})
    assert store.set_state(run.id, RunState.RUNNING, expect={RunState.QUEUED})
    got = store.get(run.id)
    assert got.state is RunState.RUNNING and got.attempts == 1 and got.started_at is not None
    assert store.set_state(run.id, RunState.FAILED, error="boom")
    got = store.get(run.id)
    assert got.finished_at is not None and got.error == "boom"
    with pytest.raises(RunNotFound):
        store.get("missing")


def test_restart_interrupts_running_runs(tmp_path) -> None:
    first = RunStore(tmp_path / "db", tmp_path / "runs")
    running, _ = first.create(new())
    queued, _ = first.create(new())
    first.set_state(running.id, RunState.RUNNING)
    first.close()
    second = RunStore(tmp_path / "db", tmp_path / "runs")
    assert second.interrupt_running() == [running.id]
    assert second.get(running.id).state is RunState.INTERRUPTED
    assert second.get(queued.id).state is RunState.QUEUED
    assert second.count_by_state()["interrupted"] == 1


def test_unknown_schema_version_is_refused(tmp_path) -> None:
    RunStore(tmp_path / "db", tmp_path / "runs").close()
    conn = sqlite3.connect(tmp_path / "db")
    conn.execute("PRAGMA user_version=99")
    conn.close()
    with pytest.raises(RuntimeError, match="schema 99"):
        RunStore(tmp_path / "db", tmp_path / "runs")
