"""Trial arenas of LocalStore (femdem_protocol.store.arena): puts into shared memory, read from other
processes, immutability, keys/delete/collect, materialization on commit, ring wrap-around falling
back to files, a SIGKILLed writer, and readers racing the writer's reuse of slots and ring space."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from femdem_protocol import keys as K
from femdem_protocol.store import CommitError, ImmutableKeyError, SnapshotNotFound
from femdem_protocol.store.local_store import LocalStore

SNAP = 82_000  # bytes of a trial snapshot


def key(gp, step, tag="it0.base", run="r1"):
    return K.snapshot_key(run, gp, step, tag)


def payload(i: int, n: int = SNAP) -> bytes:
    """Bytes that identify ``i`` everywhere (a wrong or torn copy cannot pass for another)."""
    return np.full(n // 8, i, dtype="<u8").tobytes()


def object_files(root) -> list[str]:
    return sorted(p.name for p in (root / "objects").iterdir() if not p.name.startswith(".tmp-"))


def arena_files(root) -> list[str]:
    return sorted(p.name for p in (root / "arenas").glob("*.arena"))


def run_child(code: str, *args, timeout=60) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *map(str, args)], capture_output=True,
                         text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_put_goes_to_the_arena_and_other_processes_read_it(tmp_path):
    root = tmp_path / "s"
    s = LocalStore(root)
    for g in range(3):
        s.put(key(g, 1), payload(g))
    assert object_files(root) == [] and len(arena_files(root)) == 1  # no file per put
    out = run_child("""
        import sys, hashlib
        from femdem_protocol.store.local_store import LocalStore
        from femdem_protocol import keys as K
        s = LocalStore(sys.argv[1])
        for g in range(3):
            print(hashlib.sha256(s.get(K.snapshot_key("r1", g, 1, "it0.base"))).hexdigest())
        print(s.exists(K.snapshot_key("r1", 7, 1, "it0.base")))
        s.put(K.snapshot_key("r1", 9, 1, "it0.base"), b"from-child" * 1000)  # its own arena
        # exits without close(): the arena file stays with the store directory
    """, root)
    import hashlib

    lines = out.split()
    assert lines[:3] == [hashlib.sha256(payload(g)).hexdigest() for g in range(3)] and lines[3] == "False"
    assert len(arena_files(root)) == 2 and object_files(root) == []
    assert s.get(key(9, 1)) == b"from-child" * 1000  # the writer has exited
    assert s.keys("femdem:r1:*") == sorted([key(g, 1) for g in range(3)] + [key(9, 1)])
    s.close()


def test_arena_keys_are_immutable_within_and_across_processes(tmp_path):
    root = tmp_path / "s"
    s = LocalStore(root)
    s.put(key(0, 1), b"abc")
    s.put(key(0, 1), b"abc")  # same bytes: no-op
    with pytest.raises(ImmutableKeyError):
        s.put(key(0, 1), b"abd")
    files = LocalStore(root, arena_bytes=0)  # writes files, sees the arena
    with pytest.raises(ImmutableKeyError):
        files.put(key(0, 1), b"xyz")
    files.put(key(0, 1), b"abc")
    files.put(key(1, 1), b"file")
    assert object_files(root) == [files._path(key(1, 1)).name]
    with pytest.raises(ImmutableKeyError):
        s.put(key(1, 1), b"other")  # an existing file wins over the arena
    out = run_child("""
        import sys
        from femdem_protocol.store import ImmutableKeyError
        from femdem_protocol.store.local_store import LocalStore
        s = LocalStore(sys.argv[1])
        s.put(sys.argv[2], b"abc")
        try:
            s.put(sys.argv[2], b"zzz")
            print("accepted")
        except ImmutableKeyError:
            print("refused")
    """, root, key(0, 1))
    assert out.strip() == "refused" and s.get(key(0, 1)) == b"abc"
    files.close()
    s.close()


def test_keys_delete_collect_and_delete_run_include_arena_entries(tmp_path):
    root = tmp_path / "s"
    s = LocalStore(root)
    for tag in ("it0.base", "it0.p0", "it0.p1", "it1.base"):
        s.put(key(0, 1, tag), tag.encode())
    s.put(key(0, 2), b"next step")
    assert object_files(root) == []
    assert s.keys("femdem:r1:gp:0:step:1:*") == sorted(key(0, 1, t) for t in ("it0.base", "it0.p0", "it0.p1",
                                                                               "it1.base"))
    assert s.delete([key(0, 2), key(0, 2), key(5, 5)]) == 1 and not s.exists(key(0, 2))
    with pytest.raises(SnapshotNotFound):
        s.get(key(0, 2))
    s.put(key(0, 2), b"again, other bytes")  # a deleted key may be put anew
    s.commit("r1", {0: key(0, 1, "it1.base")}, 1)
    assert object_files(root) == [s._path(key(0, 1, "it1.base")).name]  # materialized
    assert s.collect_trials("r1", 1) == 3
    assert s.keys("femdem:r1:gp:*") == [key(0, 1, "it1.base"), key(0, 2)]
    assert s.get(key(0, 2)) == b"again, other bytes"
    assert s.delete_run("r1") == 2
    assert s.keys("femdem:*") == [] and object_files(root) == []
    s.close()
    assert arena_files(root) == []  # nothing live left: close() removed the own arena


def test_commit_materializes_a_dead_writers_trials_into_durable_files(tmp_path, monkeypatch):
    from femdem_protocol.store import local_store as L

    root = tmp_path / "s"
    LocalStore(root).close()
    run_child("""
        import sys
        from femdem_protocol.store.local_store import LocalStore
        from femdem_protocol import keys as K
        s = LocalStore(sys.argv[1])
        for g in range(16):
            for it in range(2):
                s.put(K.snapshot_key("r1", g, 1, f"it{it}.base"), bytes([g, it]) * 41000)
        s.close()  # live entries: the arena stays, marked closed
    """, root)
    assert object_files(root) == [] and len(arena_files(root)) == 1
    s = LocalStore(root)
    synced = []
    real = L.LocalStore._fsync_path
    monkeypatch.setattr(L.LocalStore, "_fsync_path", lambda self, p: (real(self, p), synced.append(p.name)))
    pointers = {g: key(g, 1, "it1.base") for g in range(16)}
    s.commit("r1", pointers, 1)
    assert object_files(root) == sorted(s._path(k).name for k in pointers.values())
    assert sorted(synced) == sorted(object_files(root) + ["objects"])  # every materialized file fsync-ed
    for g, k in pointers.items():
        assert (root / "objects" / s._path(k).name).read_bytes() == bytes([g, 1]) * 41000
    assert s.keys("femdem:r1:gp:0:*") == [key(0, 1, "it0.base"), key(0, 1, "it1.base")]
    assert s.collect_trials("r1", 1) == 16
    assert arena_files(root) == []  # owner closed, nothing live: swept by the collect
    s.close()
    fresh = LocalStore(root)  # another "process" after the writer is gone
    assert {g: fresh.get(k) for g, k in fresh.get_committed("r1").pointers.items()} == \
        {g: bytes([g, 1]) * 41000 for g in range(16)}
    with pytest.raises(CommitError, match="missing"):
        fresh.commit("r1", {0: key(0, 1, "it0.base")}, 1)  # collected
    fresh.close()


def test_full_ring_or_table_falls_back_to_files_and_never_overwrites_live_data(tmp_path):
    root = tmp_path / "s"
    s = LocalStore(root, arena_bytes=3 * SNAP + 1000, arena_slots=8)
    arena_cap = 3 * SNAP + 1000
    assert arena_cap // (SNAP + 64) == 3
    for i in range(5):
        s.put(key(i, 1), payload(i))
    assert object_files(root) == sorted(s._path(key(i, 1)).name for i in (3, 4))  # ring full: files
    assert [s.get(key(i, 1)) == payload(i) for i in range(5)] == [True] * 5
    for rnd in range(6):  # wrap around many times with live entries in the way
        s.delete([key(rnd, 1)])
        for j in range(3):
            i = 10 + 3 * rnd + j
            s.put(key(i, 1), payload(i))
        live = [k for k in s.keys("femdem:r1:*")]
        for k in live:
            assert s.get(k) == payload(K.parse_snapshot_key(k)[1])
    assert len(object_files(root)) > 2  # some of those went to files
    small = LocalStore(tmp_path / "t", arena_slots=2)
    for i in range(4):
        small.put(key(i, 1), b"%d" % i)
    assert len(object_files(tmp_path / "t")) == 2 and [small.get(key(i, 1)) for i in range(4)] == \
        [b"%d" % i for i in range(4)]
    big = payload(1, 4 * SNAP)
    s.put(key(99, 1), big)  # larger than the ring
    assert s._path(key(99, 1)).name in object_files(root) and s.get(key(99, 1)) == big
    s.close()
    small.close()


_KILLED_MID_PUT = """
import sys, time
from femdem_protocol.store import arena
from femdem_protocol.store.local_store import LocalStore
import numpy as np
s = LocalStore(sys.argv[1])
for g in range(2):
    s.put(f"femdem:r1:gp:{g}:step:1:it0.base", np.full(10250, g, "<u8").tobytes())
def stall(self, i, g):
    print("writing", flush=True)
    time.sleep(600)
arena.Arena._publish = stall
s.put("femdem:r1:gp:2:step:1:it0.base", np.full(10250, 0xDEADBEEF, "<u8").tobytes())
"""


def test_sigkilled_writer_mid_put_leaves_nothing_visible(tmp_path):
    root = tmp_path / "s"
    LocalStore(root).close()
    p = subprocess.Popen([sys.executable, "-c", _KILLED_MID_PUT, str(root)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "writing"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(30)
    (arena_path,) = (root / "arenas").glob("*.arena")
    assert np.full(10250, 0xDEADBEEF, "<u8").tobytes() in arena_path.read_bytes()  # it was written ...
    s = LocalStore(root)
    assert not s.exists(key(2, 1)) and key(2, 1) not in s.keys("*")  # ... but is not visible
    with pytest.raises(SnapshotNotFound):
        s.get(key(2, 1))
    assert [s.get(key(g, 1)) for g in range(2)] == [payload(g, 82_000) for g in range(2)]
    s.put(key(2, 1), b"new")  # the killed writer's lock is gone; the key is free
    assert s.get(key(2, 1)) == b"new"
    assert s.delete([key(0, 1), key(1, 1)]) == 2
    assert len(arena_files(root)) == 1  # the dead writer's arena is swept, only the own one is left
    s.close()


def test_reader_racing_a_reuse_gets_not_found_never_wrong_bytes(tmp_path):
    """Deterministic interleaving: while a reader copies an entry, the entry is deleted and its
    slot and ring space reused by another key; the reader must not return the copy."""
    from femdem_protocol.store import arena as A

    root = tmp_path / "s"
    writer = LocalStore(root, arena_bytes=SNAP + 4096, arena_slots=1)  # one entry: everything reused
    reader = LocalStore(root, arena_bytes=0)
    writer.put(key(0, 1), payload(0))
    assert reader.get(key(0, 1)) == payload(0)
    (a,) = reader._arenas.known.values()
    real = A.Arena._copy
    state = {"calls": 0}

    def racing_copy(self, start, n):
        state["calls"] += 1
        if state["calls"] == 2:  # after the key check, before the data copy
            writer.delete([key(0, 1)])
            writer.put(key(1, 1), payload(1))
            assert int(self.off[0]) == 0 and int(self.length[0]) == SNAP  # same slot and region
        return real(self, start, n)

    a._copy = racing_copy.__get__(a)
    with pytest.raises(SnapshotNotFound):
        reader.get(key(0, 1))
    assert state["calls"] >= 2
    del a._copy
    assert reader.get(key(1, 1)) == payload(1)
    writer.close()
    reader.close()


_CHURN = """
import os, sys, time
from femdem_protocol.store.local_store import LocalStore
import numpy as np
s = LocalStore(sys.argv[1], arena_bytes=4 * 82_000, arena_slots=3)
stop = sys.argv[2]
hang = time.monotonic() + 300   # only bounds a hang if the test process died
i = 0
while not os.path.exists(stop) and time.monotonic() < hang:
    s.put(f"femdem:r1:gp:{i}:step:1:it0.base", np.full(10250, i, "<u8").tobytes())
    if i >= 2:
        s.delete([f"femdem:r1:gp:{i - 2}:step:1:it0.base"])
    i += 1
print(i)
"""


def test_reader_in_another_process_racing_a_churning_writer(tmp_path):
    """A writer process puts and deletes keys (3 arena slots, reused) until the reader has read 50
    distinct keys with the right bytes while they churn (counters, not a time box: the writer stops on
    the reader's signal, so a slow machine only takes longer); a generous timeout fails loudly."""
    root = tmp_path / "s"
    stop = tmp_path / "stop"
    LocalStore(root).close()
    p = subprocess.Popen([sys.executable, "-c", _CHURN, str(root), str(stop)], stdout=subprocess.PIPE, text=True)
    s = LocalStore(root, arena_bytes=0)
    seen, misses = set(), 0
    deadline = time.monotonic() + 120
    try:
        while len(seen) < 50:
            if time.monotonic() > deadline or p.poll() is not None:
                pytest.fail(f"the reader saw {len(seen)} of 50 keys (writer exit code {p.poll()}) within 120 s")
            for k in s.keys("femdem:r1:*"):  # live when listed, often deleted and reused when read
                try:
                    got = s.get(k)
                except SnapshotNotFound:
                    misses += 1
                    continue
                assert got == payload(K.parse_snapshot_key(k)[1], 82_000), f"wrong bytes for {k}"
                seen.add(k)
    finally:
        stop.touch()
    n_put = int(p.communicate(timeout=60)[0])
    assert p.returncode == 0 and n_put >= len(seen) >= 50, (n_put, len(seen), misses)
    s.close()


def test_store_from_before_the_arenas_keeps_its_files_immutable(tmp_path):
    """The lock file's filter of file keys is filled from objects/ when a store that predates
    it (files only, no arenas/lock) is opened: a put of different bytes is still refused."""
    root = tmp_path / "s"
    old = LocalStore(root, arena_bytes=0)
    old.put(key(0, 1), b"old file")
    old.close()
    (root / "arenas" / "lock").unlink()
    s = LocalStore(root)
    with pytest.raises(ImmutableKeyError):
        s.put(key(0, 1), b"new bytes")
    s.put(key(0, 1), b"old file")
    assert s.get(key(0, 1)) == b"old file" and arena_files(root) == []  # no arena entry made
    s.close()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_forked_child_writes_its_own_arena(tmp_path):
    root = tmp_path / "s"
    s = LocalStore(root)
    s.put(key(0, 1), b"parent")
    parent_arena = s._arenas.own.path.name
    pid = os.fork()
    if pid == 0:  # child: the inherited store must not write into the parent's arena
        code = 1
        try:
            s.put(key(1, 1), b"child")
            code = 0 if s._arenas.own.path.name != parent_arena else 2
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0
    assert len(arena_files(root)) == 2 and s.get(key(1, 1)) == b"child" and s.get(key(0, 1)) == b"parent"
    s.close()


def test_random_puts_and_deletes_against_a_model(tmp_path):
    """Random sizes, random deletes, a small ring and slot table (wrap-around, stepping over
    live entries, reclaiming slots, file fallback): every live key reads back its own bytes,
    deleted keys are gone, and the arena's live entries never overlap."""
    rng = np.random.default_rng(7)
    s = LocalStore(tmp_path / "s", arena_bytes=64 * 1024, arena_slots=6)
    model: dict[str, bytes] = {}
    for i in range(600):
        if model and rng.random() < 0.45:
            doomed = list(rng.choice(sorted(model), size=min(len(model), int(rng.integers(1, 3))), replace=False))
            assert s.delete(doomed) == len(doomed)
            for k in doomed:
                del model[k]
        k = key(i, 1)
        model[k] = payload(i, int(rng.integers(1, 3000)) * 8)
        s.put(k, model[k])
        if i % 50 == 0:
            assert s.keys("femdem:r1:*") == sorted(model)
    assert {k: s.get(k) for k in model} == model
    a = s._arenas.own
    spans = sorted((a.off[i], a.off[i] + a.klen[i] + a.length[i]) for i in a.live_slots())
    assert all(e0 <= s1 for (_, e0), (s1, _) in zip(spans, spans[1:]))
    assert 0 < len(object_files(tmp_path / "s")) < len(model) + 600  # both paths were used
    s.close()


def test_wrap_with_only_older_live_entries_ahead_terminates(tmp_path):
    """After the newest entries were deleted, every live entry lies ahead of the ring head; a
    put that must wrap then steps over them (or falls back to a file) instead of cycling."""
    from femdem_protocol.store import arena as A

    n = 8192
    need = A._round_up(len(key(0, 1).encode()) + n, A._ALIGN)
    s = LocalStore(tmp_path / "s", arena_bytes=3 * need, arena_slots=3)
    for g in range(3):  # a, b, c fill the ring
        s.put(key(g, 1), payload(g, n))
    s.delete([key(0, 1)])
    s.put(key(3, 1), payload(3, n))  # d reuses a's place at the start
    s.delete([key(3, 1)])  # the newest entry goes: b and c are both ahead of the head
    size = s._arenas.own.ring_size
    big = payload(4, size - need)  # longer than the room between the head and the end
    assert len(key(4, 1)) + len(big) > size - need
    s.put(key(4, 1), big)
    assert [s.get(key(g, 1)) for g in (1, 2)] == [payload(1, n), payload(2, n)] and s.get(key(4, 1)) == big
    s.close()
