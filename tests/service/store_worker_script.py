"""Helper process for the local-store concurrency test (run with subprocess).

argv: store_url, worker_index, n_keys. Writes shared keys (same bytes from every process), private
keys, races on one contested key with its own bytes, commits its own run; prints a JSON summary.
"""
import json
import sys

from femdem_protocol.store import ImmutableKeyError, open_store

url, index, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
store = open_store(url)
won = 0
for i in range(n):
    store.put(f"femdem:shared:gp:{i}:step:1:base", f"shared-{i}".encode() * 100)
    store.put(f"femdem:p{index}:gp:{i}:step:1:base", f"own-{index}-{i}".encode())
    try:
        store.put(f"femdem:race:gp:{i}:step:1:base", f"w{index}".encode())
        won += 1
    except ImmutableKeyError:
        pass
    store.commit(f"p{index}", {i: f"femdem:p{index}:gp:{i}:step:1:base"}, 1)
print(json.dumps({"won": won}))
