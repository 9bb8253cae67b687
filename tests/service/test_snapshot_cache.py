"""The worker's LRU cache of immutable snapshots, on a real local store."""
from __future__ import annotations

import pytest

from femdem_protocol.store import SnapshotNotFound, open_store
from femdem_rve.worker.kinds import SnapshotCache


def test_cache_hits_and_evicts_least_recently_used(tmp_path) -> None:
    store = open_store(f"local:{tmp_path}")
    for k in "abc":
        store.put(f"femdem:r:gp:0:step:0:{k}", k.encode() * 100)
    cache = SnapshotCache(max_bytes=250)  # room for two 100-byte snapshots
    key = "femdem:r:gp:0:step:0:{}".format
    assert cache.get(store, key("a")) == b"a" * 100 and cache.misses == 1
    assert cache.get(store, key("a")) == b"a" * 100 and cache.hits == 1
    cache.get(store, key("b"))
    cache.get(store, key("a"))          # a is now the most recent
    cache.get(store, key("c"))          # evicts b
    store.delete([key("a"), key("b")])
    assert cache.get(store, key("a")) == b"a" * 100   # still cached (immutable: same bytes)
    with pytest.raises(SnapshotNotFound):
        cache.get(store, key("b"))      # evicted, and gone from the store
    store.close()
