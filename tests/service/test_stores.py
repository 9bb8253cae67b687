"""Snapshot stores: the same contract for the local and the Redis store, plus Redis durability
(kill -9 / restart with AOF) and local-store sharing between processes."""
from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from femdem_protocol import keys as K
from femdem_protocol.store import (CommitError, ImmutableKeyError, SnapshotNotFound, open_store)
from femdem_protocol.store.local_store import LocalStore


@pytest.fixture(params=["local", pytest.param("redis", marks=pytest.mark.redis)])
def store(request, tmp_path):
    if request.param == "local":
        s = open_store(f"local:{tmp_path / 'store'}")
    else:
        s = open_store(request.getfixturevalue("redis_server").url)
    yield s
    s.close()


def key(gp, step, tag="it0.base", run="r1"):
    return K.snapshot_key(run, gp, step, tag)


def test_put_get_immutable(store):
    store.put(key(0, 1), b"abc")
    store.put(key(0, 1), b"abc")  # same bytes: idempotent
    with pytest.raises(ImmutableKeyError):
        store.put(key(0, 1), b"abd")
    assert store.get(key(0, 1)) == b"abc" and store.exists(key(0, 1))
    with pytest.raises(SnapshotNotFound):
        store.get(key(9, 9))
    assert not store.exists(key(9, 9))


def test_commit_pointers_and_refusals(store):
    for g in range(3):
        store.put(key(g, 1), b"s1-%d" % g)
    assert store.get_committed("r1").step == -1
    store.commit("r1", {g: key(g, 1) for g in range(3)}, 1)
    c = store.get_committed("r1")
    assert c.step == 1 and c.pointers == {g: key(g, 1) for g in range(3)}
    with pytest.raises(CommitError, match="missing"):
        store.commit("r1", {0: key(0, 2), 1: key(1, 1)}, 2)  # gp 0's snapshot does not exist
    assert store.get_committed("r1") == c  # nothing changed: all or nothing
    store.put(key(0, 2), b"s2")
    store.commit("r1", {0: key(0, 2)}, 2)
    with pytest.raises(CommitError, match="older"):
        store.commit("r1", {0: key(0, 1)}, 1)
    assert store.get_committed("r1").pointers[0] == key(0, 2)
    assert store.verify() == {} and store.runs() == ["r1"]


def test_collect_trials_and_delete_run(store):
    for tag in ("it0.base", "it0.p0", "it0.p1", "it1.base"):
        store.put(key(0, 1, tag), tag.encode())
    with pytest.raises(CommitError):
        store.collect_trials("r1", 1)  # not committed yet
    store.commit("r1", {0: key(0, 1, "it1.base")}, 1)
    assert store.collect_trials("r1", 1) == 3
    assert store.keys("femdem:r1:gp:*") == [key(0, 1, "it1.base")]
    store.put(key(0, 0, "init", run="other"), b"o")
    store.set_meta("r1", b"\x80")
    assert store.get_meta("r1") == b"\x80"
    assert store.delete_run("r1") == 1
    assert store.get_committed("r1").step == -1 and store.get_meta("r1") is None
    assert store.exists(key(0, 0, "init", run="other"))


def test_delete_prefix(store):
    for g in range(3):
        store.put(key(g, 1), b"a")
    store.put(key(0, 1, run="r2"), b"b")
    assert store.delete_prefix("femdem:r1:gp:") == 3
    assert store.keys("femdem:*") == [key(0, 1, run="r2")]
    with pytest.raises(ValueError):
        store.delete_prefix("")


def test_commit_is_atomic_for_readers(store):
    n_gp, steps = 20, 15
    for s in range(1, steps + 1):
        for g in range(n_gp):
            store.put(key(g, s), b"x")
    seen, stop = [], threading.Event()

    def reader():
        while not stop.is_set():
            c = store.get_committed("r1")
            seen.append({K.parse_snapshot_key(k)[2] for k in c.pointers.values()} | {c.step})

    t = threading.Thread(target=reader)
    t.start()
    for s in range(1, steps + 1):
        store.commit("r1", {g: key(g, s) for g in range(n_gp)}, s)
    stop.set()
    t.join()
    assert seen and all(len(x) == 1 or x == {-1} for x in seen), "a reader saw a mix of steps"


@pytest.mark.redis
def test_redis_settings_checked_at_connect(redis_server):
    import redis

    r = redis.Redis.from_url(redis_server.url)
    r.config_set("maxmemory-policy", "allkeys-lru")
    s = open_store(redis_server.url)
    assert r.config_get("maxmemory-policy")["maxmemory-policy"] == "noeviction"
    assert s.durability in ("waitaof", "appendfsync-always")
    s.put(key(0, 1), b"trial", ttl_s=60)
    assert 0 < r.ttl(key(0, 1)) <= 60  # trial keys expire ...
    s.commit("r1", {0: key(0, 1)}, 1)
    assert r.ttl(key(0, 1)) == -1  # ... committed ones do not
    s.close()


@pytest.mark.redis
def test_redis_without_aof_refused_unless_not_strict(redis_server):
    import redis

    from femdem_protocol.store import DurabilityError

    redis.Redis.from_url(redis_server.url).config_set("appendonly", "no")
    with pytest.raises(DurabilityError, match="appendonly"):
        open_store(redis_server.url)
    with pytest.warns(RuntimeWarning):
        open_store(redis_server.url + "?strict=0").close()


@pytest.mark.redis
def test_redis_commit_survives_kill_and_restart(redis_server):
    s = open_store(redis_server.url)
    for g in range(5):
        s.put(key(g, 3), b"committed-%d" % g)
    s.commit("r1", {g: key(g, 3) for g in range(5)}, 3)
    redis_server.kill()  # SIGKILL right after the commit returned
    redis_server.start()
    assert s.verify() == {}  # the same store object reconnects (retry with backoff)
    c = s.get_committed("r1")
    assert c.step == 3 and s.get(c.pointers[4]) == b"committed-4"
    s.close()


@pytest.mark.redis
def test_redis_calls_retry_while_server_restarts(redis_server, monkeypatch):
    """A command sent while the server is down fails, backs off and succeeds once the server is back:
    the server is restarted from inside the client's first backoff (``ExponentialBackoff.compute``, called
    once per failed attempt by redis' retry loop), so the count of failed attempts, not a clock, shows
    that the call retried."""
    from redis.backoff import ExponentialBackoff

    s = open_store(redis_server.url)
    s.put(key(0, 1), b"v")
    redis_server.kill()
    compute, failures = ExponentialBackoff.compute, []

    def restart_on_first_failure(self, n):
        failures.append(n)
        if len(failures) == 1:
            redis_server.start()            # waits until the server answers PING
        return compute(self, n)

    monkeypatch.setattr(ExponentialBackoff, "compute", restart_on_first_failure)
    assert s.get(key(0, 1)) == b"v"        # retried until the server was back
    assert failures and failures[0] == 1, failures
    s.close()


def test_local_store_shared_by_processes(tmp_path):
    url = f"local:{tmp_path / 'shared'}"
    LocalStore(tmp_path / "shared").close()
    script = Path(__file__).with_name("store_worker_script.py")
    procs = [subprocess.Popen([sys.executable, str(script), url, str(i), "40"], stdout=subprocess.PIPE,
                              text=True) for i in range(2)]
    outs = [json.loads(p.communicate(timeout=60)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sum(o["won"] for o in outs) == 40  # each contested key has exactly one writer
    s = open_store(url)
    for i in range(40):
        assert s.get(f"femdem:shared:gp:{i}:step:1:base") == f"shared-{i}".encode() * 100
        assert s.get(f"femdem:race:gp:{i}:step:1:base") in (b"w0", b"w1")
    assert s.get_committed("p0").pointers == {i: f"femdem:p0:gp:{i}:step:1:base" for i in range(40)}
    assert s.get_committed("p1").step == 1
    assert not list((tmp_path / "shared" / "objects").glob(".tmp-*"))  # nothing half-written left


def test_open_store_urls(tmp_path):
    s = open_store(f"local://{tmp_path}/a")
    assert isinstance(s, LocalStore) and s.root == tmp_path / "a"
    with pytest.raises(ValueError, match="scheme"):
        open_store("s3://bucket")
    with pytest.raises(ValueError):
        open_store("local:")


def _open_local(root, q):
    from femdem_protocol.store.local_store import LocalStore

    try:
        LocalStore(root).close()
        q.put("ok")
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        q.put(repr(exc))


def test_local_store_opened_by_many_processes_at_once(tmp_path):
    """Workers starting together on a new store race for SQLite's journal-mode change."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    for trial in range(3):
        q = ctx.Queue()
        procs = [ctx.Process(target=_open_local, args=(str(tmp_path / f"s{trial}"), q)) for _ in range(6)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
        assert [q.get(timeout=5) for _ in procs] == ["ok"] * len(procs)


def test_local_put_publishes_without_replacing_with_and_without_renameat2(tmp_path, monkeypatch):
    """The atomic publish of LocalStore.put: renameat2(RENAME_NOREPLACE), and the link + unlink
    fallback (a file system without it): both refuse different bytes under an existing key,
    accept the same bytes again and leave no temporary file behind."""
    from femdem_protocol.store import local_store as L

    for fallback in (False, True):
        if fallback:
            monkeypatch.setattr(L, "_RENAMEAT2", None)
        store = L.LocalStore(tmp_path / f"s{int(fallback)}", arena_bytes=0)  # puts write files
        store.put("femdem:r:gp:0:step:1:a", b"one")
        store.put("femdem:r:gp:0:step:1:a", b"one")  # a retried job: same bytes, accepted
        with pytest.raises(ImmutableKeyError):
            store.put("femdem:r:gp:0:step:1:a", b"two")
        assert store.get("femdem:r:gp:0:step:1:a") == b"one"
        assert [p.name for p in store.objects.iterdir() if p.name.startswith(".tmp-")] == []
        store.close()


def test_local_commit_fsyncs_every_snapshot_and_a_failed_fsync_commits_nothing(tmp_path, monkeypatch):
    """LocalStore.commit fsyncs the snapshots it points to concurrently: every one of them (and
    the directory) is fsync-ed before the pointers move, and one failing fsync fails the commit
    and leaves the committed step and pointers as they were."""
    from femdem_protocol.store import local_store as L

    store = L.LocalStore(tmp_path / "s")
    keys = {g: K.snapshot_key("run1", g, 1, "it0.base") for g in range(16)}
    for k in keys.values():
        store.put(k, k.encode())
    synced: list[str] = []
    lock = threading.Lock()
    real = L.LocalStore._fsync_path

    def recording(self, path):
        real(self, path)
        with lock:
            synced.append(Path(path).name)

    monkeypatch.setattr(L.LocalStore, "_fsync_path", recording)
    store.commit("run1", keys, 1)
    assert sorted(synced) == sorted([store._path(k).name for k in keys.values()] + [store.objects.name])
    assert store.get_committed("run1").pointers == keys

    keys2 = {g: K.snapshot_key("run1", g, 2, "it0.base") for g in range(16)}
    for k in keys2.values():
        store.put(k, k.encode())
    bad = store._path(keys2[7]).name

    def failing(self, path):
        if Path(path).name == bad:
            raise OSError(5, "Input/output error", str(path))
        real(self, path)

    monkeypatch.setattr(L.LocalStore, "_fsync_path", failing)
    with pytest.raises(OSError):
        store.commit("run1", keys2, 2)
    committed = store.get_committed("run1")
    assert (committed.step, committed.pointers) == (1, keys)
    store.close()
