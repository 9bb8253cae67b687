"""What the service benchmark's overhead figures rest on: the per-stage trace of ``dem`` jobs, the
worker's per-store snapshot cache and its cache of DEM parameter objects, the results of a worker
stopped right after its last job (no hand-off wait in the compute thread any more)."""
from __future__ import annotations

import dataclasses
import signal

import numpy as np
import pytest

from femdem_studies.bench.service import STAGES, stage_ledger
from femdem_macro.service import BrokerClient, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol import keys as K
from femdem_protocol.messages import Job
from femdem_protocol.store import open_store
from femdem_rve.worker import kinds

WORKER_ARGS = ["--no-warmup", "--heartbeat-s", "0.5", "--prefetch", "1"]


def _tiny_rve():
    """Three discs in a 20 mm cell, two of them touching: (params, snapshot bytes)."""
    from femdem_rve.packing import make_state
    from femdem_rve.params import DemParams
    from femdem_rve.snapshot import encode

    p = DemParams(kn=1e6, E=1.0, max_steps=10, fixed_steps=5)
    r = np.array([1e-3, 1e-3, 1.2e-3])
    s = np.array([[0.2, 0.2], [0.2 + 2.0e-3 / 0.02, 0.2], [0.6, 0.6]])
    return p, encode(make_state(r, s, np.eye(2) * 0.02, p))


def test_stage_ledger_adds_up_to_the_wall_time_of_a_traced_map(tmp_path):
    """Traced dem jobs through a broker and ONE worker: the ledger's stages are non-negative and sum
    to the measured wall time of the map (to float rounding, 1e-9 s), its DEM part is the sum of the
    jobs' run_increment times, and the base jobs' trial snapshots are stored uncompressed (flag bit
    0 of the snapshot header clear) and decode to states that ran the increment."""
    import struct

    from femdem_rve.snapshot import decode

    params, snapshot = _tiny_rve()
    url = f"local:{tmp_path / 's'}"
    store = open_store(url)
    key = K.snapshot_key("t", 0, 0, "init")
    store.put(key, snapshot)
    plain = dataclasses.asdict(params)
    jobs = [Job(kind="dem", run="t", gp=0, step=1, snapshot_key=key, params=plain, mode="fixed", trace=True,
                trial_key=K.snapshot_key("t", 0, 1, f"it{i}.base") if i % 3 == 0 else None,
                dF=np.eye(2)[None] * 1e-6 * (i + 1)) for i in range(7)]
    # a Gauss point's runs in one job: its DEM part is the sum of its runs' times
    jobs.append(Job(kind="dem", run="t", gp=0, step=1, snapshot_key=key, params=plain, mode="fixed", trace=True,
                    trial_key=K.snapshot_key("t", 0, 1, "gp.base"),
                    dF=np.array([np.eye(2) * 1e-6, np.eye(2) * 2e-6, np.eye(2) * 3e-6])))
    with Broker(config=BrokerConfig(heartbeat_s=0.5)) as broker, \
            LocalPool(1, broker.backend_url, url, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1, 120)
        with BrokerClient(broker.frontend_url) as client:
            client.map(jobs[:1])  # warm the worker's caches
            import time

            t0 = time.perf_counter()
            results = client.map(jobs)
            t1 = time.perf_counter()
    ledger = stage_ledger(t0, t1, results)
    assert all(ledger[k] >= 0.0 for k in STAGES), ledger
    assert abs(sum(ledger[k] for k in ("dem", *STAGES)) - (t1 - t0)) < 1e-9
    assert len(results[-1].runs) == 2
    run_times = [r.info["time_s"] for r in results] + [x["time_s"] for x in results[-1].runs]
    assert ledger["dem"] == pytest.approx(sum(run_times), rel=0, abs=1e-9)
    stamps = ("recv", "dequeued", "start", "loaded", "dem_end", "encoded", "stored", "done")
    for r in results:
        tr = r.info["trace"]
        assert [tr[a] <= tr[b] for a, b in zip(stamps[1:], stamps[2:])] == [True] * 6, tr
        assert tr["recv"] <= tr["dequeued"]
    for r in results[:7:3] + results[-1:]:
        blob = store.get(r.trial_key)
        assert struct.unpack_from("<4sHHI", blob)[2] & 1 == 0  # not zlib-compressed
        assert decode(blob).step == decode(snapshot).step + r.info["steps"]
    store.close()


def test_snapshot_cache_keeps_stores_apart(tmp_path):
    """Keys are immutable within a store only: the same key in two stores gives each store's bytes."""
    a, b = open_store(f"local:{tmp_path / 'a'}"), open_store(f"local:{tmp_path / 'b'}")
    key = "femdem:r:gp:0:step:0:init"
    a.put(key, b"A" * 10)
    b.put(key, b"B" * 10)
    cache = kinds.SnapshotCache()
    assert cache.get(a, key) == b"A" * 10 and cache.get(b, key) == b"B" * 10
    assert cache.get(a, key) == b"A" * 10 and (cache.hits, cache.misses) == (1, 2)
    a.close()
    b.close()


def test_params_cache_reuses_equal_parameters_and_keeps_types_apart():
    from femdem_rve.from_scene import params_from_dict
    from femdem_rve.params import DemParams

    d = dataclasses.asdict(DemParams(kn=1e6, max_steps=10))
    cache = kinds.ParamsCache(max_items=2)
    p1 = cache.get(d, params_from_dict)
    assert cache.get(dict(d), params_from_dict) is p1 and p1 == DemParams(**d)
    assert p1.__dict__.get("_digest") == p1.digest()  # computed once, when cached
    as_float = cache.get({**d, "max_steps": 10.0}, params_from_dict)  # 10 == 10.0, other type
    assert as_float is not p1 and as_float.max_steps == 10.0 and isinstance(as_float.max_steps, float)
    cache.get({**d, "kn": 2e6}, params_from_dict)  # evicts p1 (max_items=2)
    assert cache.get(d, params_from_dict) is not p1
    with pytest.raises(ValueError, match="unknown DemParams fields"):
        cache.get({**d, "bogus": 1}, params_from_dict)


def test_worker_stopped_during_its_job_delivers_the_result(tmp_path):
    """SIGTERM while the only worker runs a job: its result still reaches the client (the compute
    thread no longer waits for the socket thread to forward it, so the stop waits until every result
    handed to the socket thread has been forwarded); a lost result would leave the job without a
    worker and the map would time out."""
    import threading
    import time

    with Broker(config=BrokerConfig(heartbeat_s=0.5)) as broker, \
            LocalPool(1, broker.backend_url, None, worker_args=[*WORKER_ARGS[:-1], "0"]) as pool:
        broker.wait_for_workers(1, 120)
        name = broker.workers()[0]["name"]
        out: dict = {}
        started = tmp_path / "started"

        def run() -> None:
            with BrokerClient(broker.frontend_url) as client:
                job = Job(kind="noop", params={"sleep_s": 1.0, "started_file": str(started)}, dF=np.eye(2)[None] * 3)
                out["results"] = client.map([job], timeout_s=10)

        t = threading.Thread(target=run)
        t.start()
        # wait until the job runs in the worker (in flight at the broker is not enough: a job still in
        # the socket or the worker's queue is correctly handed back by the stop, and with no other
        # worker the map would then time out)
        deadline = time.monotonic() + 10
        while not started.exists() and time.monotonic() < deadline:
            time.sleep(0.005)
        assert started.exists(), "the job never started"
        pool.kill(0, signal.SIGTERM)
        t.join(15)
        assert pool.processes[0].wait(10) == 0  # a graceful stop
    (r,) = out["results"]
    assert r.P[0, 0, 0] == 3.0 and r.worker == name


class _SlowStore:
    """A local store whose ``put`` takes ``delay_s`` longer (and records when each one returned), or
    fails with ``fail`` (an exception instance); everything else is the local store's."""

    def __init__(self, inner, delay_s: float = 0.0, fail: Exception | None = None):
        self.inner, self.delay_s, self.fail = inner, delay_s, fail
        self.url = inner.url + "#slow"
        self.put_done: dict[str, float] = {}

    def put(self, key, data, *, ttl_s=None):
        import time

        if self.fail is not None:
            raise self.fail
        time.sleep(self.delay_s)
        self.inner.put(key, data, ttl_s=ttl_s)
        self.put_done[key] = time.perf_counter()

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _serve(worker):
    import threading

    t = threading.Thread(target=worker.run, daemon=True)
    t.start()
    return t


def test_write_behind_completion_equals_the_direct_one(tmp_path):
    """The writer thread's completion of a base job gives the direct call's P, info and snapshot
    bytes (same encoder, same put), and a perturbed job is never deferred."""
    from femdem_rve.worker.kinds import Deferred

    params, snapshot = _tiny_rve()
    store = open_store(f"local:{tmp_path / 's'}")
    key = K.snapshot_key("t", 0, 0, "init")
    store.put(key, snapshot)
    base = Job(id="b", kind="dem", run="t", gp=0, step=1, snapshot_key=key, dF=np.eye(2)[None] * 2e-6,
               trial_key=K.snapshot_key("t", 0, 1, "direct"), params=dataclasses.asdict(params), mode="fixed")
    direct = kinds.run_dem(base, kinds.JobContext(store=store))
    later = kinds.run_dem(dataclasses.replace(base, trial_key=K.snapshot_key("t", 0, 1, "behind")),
                          kinds.JobContext(store=store, write_behind=True))
    assert isinstance(later, Deferred) and not store.exists(K.snapshot_key("t", 0, 1, "behind"))
    res = later.complete()
    assert res.P.tobytes() == direct.P.tobytes()
    assert store.get(res.trial_key) == store.get(direct.trial_key)
    same = ("sigma", "steps", "unbalanced", "n_contacts", "converged")
    assert {k: res.info[k] for k in same} == {k: direct.info[k] for k in same}
    pert = dataclasses.replace(base, id="p", trial_key=None)
    assert not isinstance(kinds.run_dem(pert, kinds.JobContext(store=store, write_behind=True)), Deferred)
    store.close()


def test_write_behind_result_leaves_only_after_its_snapshot_is_stored(tmp_path):
    """A worker whose store takes 0.3 s per put: each base job's result reaches the client after
    its put returned (the write-behind thread sends it only then), the perturbed job computed
    meanwhile is answered too; a put that fails turns the result into a Failure naming the error."""
    import time

    from femdem_rve.worker import Worker, WorkerConfig

    params, snapshot = _tiny_rve()
    inner = open_store(f"local:{tmp_path / 's'}")
    key = K.snapshot_key("t", 0, 0, "init")
    inner.put(key, snapshot)
    plain = dataclasses.asdict(params)
    for fail in (None, ValueError("disk on fire")):
        store = _SlowStore(inner, delay_s=0.3, fail=fail)
        with Broker(config=BrokerConfig(heartbeat_s=0.5)) as broker:
            worker = Worker(WorkerConfig(broker.backend_url, heartbeat_s=0.5, prefetch=1, write_behind=True), store)
            thread = _serve(worker)
            broker.wait_for_workers(1, 60)
            tag = "fail" if fail else "ok"
            jobs = [Job(kind="dem", run="t", gp=0, step=1, snapshot_key=key, params=plain, mode="fixed",
                        trial_key=K.snapshot_key("t", 0, 1, f"{tag}{i}") if i != 1 else None,
                        dF=np.eye(2)[None] * 1e-6 * (i + 1)) for i in range(3)]
            with BrokerClient(broker.frontend_url) as client:
                got = {}
                for job in jobs:  # one job per map: its answer's arrival time is the map's return
                    (r,) = client.map([job], timeout_s=30, raise_on_failure=False)
                    got[job.trial_key] = (r, time.perf_counter())
            worker.request_stop()
            thread.join(10)
        for trial, (r, t_back) in got.items():
            if trial is None:
                assert r.op == "result" and r.trial_key is None
            elif fail is None:
                assert r.op == "result" and inner.exists(r.trial_key)
                assert store.put_done[r.trial_key] < t_back
            else:
                assert r.op == "failure" and "disk on fire" in r.error and not inner.exists(trial)
    inner.close()
