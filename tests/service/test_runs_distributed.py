"""Whole two-scale runs through the RVE service with real processes (workers, redis-server).

Every run is the reduced demo scene of :mod:`run_helpers` (60-grain RVEs, 16 Gauss points, 2 macro
steps). The reference is the embedded run (``workers=0``: RVE jobs in this process); a distributed
run must reproduce its ``results.json`` curve and per-step Gauss-point P *bitwise* (tolerance 0),
whatever the number of workers, the store, a worker killed mid-job or a store restart.
"""
from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest
from run_helpers import assert_same_results, small_scene, start_worker, wait_until

from femdem_macro.api.serve import BrokerHost
from femdem_macro.rve_setup import run_id_of
from femdem_macro.runner import execute
from femdem_protocol.store import open_store

pytestmark = pytest.mark.timeout(240)

HERE = Path(__file__).resolve().parent



def _run_in_thread(out: Path, **kw) -> tuple[threading.Thread, dict]:
    box: dict = {"events": []}

    def target() -> None:
        try:
            box["summary"] = execute(small_scene(), out, on_event=box["events"].append, **kw)
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            box["error"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    return t, box


def _steps_done(box: dict) -> int:
    return sum(1 for e in box["events"] if e.get("type") == "step")


@pytest.mark.parametrize("workers", [1, 2, pytest.param(4, marks=pytest.mark.slow)])
def test_distributed_run_equals_embedded_local_store(reference, tmp_path, workers) -> None:
    summary = execute(small_scene(), tmp_path / "run", workers=workers)
    assert summary["completed"] and summary["workers"] == workers
    assert_same_results(reference, tmp_path / "run")


@pytest.mark.slow  # the redis-restart test below also runs 2 workers on redis-server and compares bitwise
def test_distributed_run_equals_embedded_redis_store(reference, tmp_path, redis_server) -> None:
    out = tmp_path / "run"
    summary = execute(small_scene(), out, workers=2, store_url=redis_server.url)
    assert summary["completed"]
    assert_same_results(reference, out)
    store = open_store(redis_server.url)
    try:
        assert store.get_committed(run_id_of(out)).step == 2
        assert store.verify() == {}
    finally:
        store.close()


def test_worker_killed_mid_job_run_completes_identically(reference, tmp_path) -> None:
    store_url = f"local:{tmp_path / 'store'}"
    with BrokerHost("tcp://127.0.0.1:*", store_url, workers=2) as host:
        host.broker.wait_for_workers(2, 120)
        t, box = _run_in_thread(tmp_path / "run", workers=0, store_url=store_url,
                                broker_url=host.broker.frontend_url)
        # a job is running on worker 0 once the broker has sent it more jobs than it answered
        wait_until(lambda: host.broker.stats().get("done", 0) >= 20 and
                   any(w["in_flight"] for w in host.broker.workers()), 120, "jobs in flight")
        pid = host.pool.kill(0, signal.SIGKILL)
        t.join(200)
        assert not t.is_alive() and "error" not in box, box.get("error")
        stats = host.broker.stats()
        assert host.pool.restarts >= 1 and pid not in host.pool.pids()
        assert stats.get("workers_lost", 0) + stats.get("workers_expired", 0) >= 1, stats
        assert stats.get("redispatched", 0) >= 1, stats  # the killed worker's job ran again elsewhere
    assert_same_results(reference, tmp_path / "run")


@pytest.mark.parametrize("outage_s", [1.0, pytest.param(30.0, marks=pytest.mark.slow)])
def test_redis_killed_and_restarted_mid_run_loses_no_committed_step(reference, tmp_path, redis_server,
                                                                     outage_s) -> None:
    """1 s: the store's retries (exponential backoff, ≈ 4.5 s budget) ride it out and the run goes on;
    30 s: the retries (3 attempts × ≈ 5.5 s) run out, the run fails naming the store, and ``resume=True`` finishes it."""
    out = tmp_path / "run"
    run = run_id_of(out)
    with BrokerHost("tcp://127.0.0.1:*", redis_server.url, workers=2) as host:
        host.broker.wait_for_workers(2, 120)
        t, box = _run_in_thread(out, workers=0, store_url=redis_server.url, broker_url=host.broker.frontend_url)
        wait_until(lambda: _steps_done(box) >= 1, 120, "the first committed step")
        store = open_store(redis_server.url)
        committed_before = store.get_committed(run).step
        store.close()
        assert committed_before >= 1
        done_at_kill = host.broker.stats().get("done", 0)
        redis_server.kill()  # SIGKILL, mid-way through step 2's jobs
        time.sleep(outage_s)  # the outage's length is the scenario (no synchronisation, no assert on time)
        redis_server.start()  # same port and directory: the AOF is replayed
        assert host.broker.stats().get("done", 0) < done_at_kill + 150, "the outage did not fall inside the run"
        t.join(200)
        assert not t.is_alive()
        resumed = "error" in box
        if resumed:  # failed cleanly (retries exhausted): resume from the last committed step
            assert "store" in str(box["error"]).lower() or "connection" in str(box["error"]).lower(), box["error"]
            summary = execute(small_scene(), out, workers=0, store_url=redis_server.url,
                              broker_url=host.broker.frontend_url, resume=True)
            assert summary["resumed_from_step"] >= committed_before
        print(f"redis outage: run {'failed and was resumed' if resumed else 'continued'}; "
              f"broker stats {host.broker.stats()}")
    store = open_store(redis_server.url)
    try:
        assert store.get_committed(run).step == 2
        assert store.verify() == {}, "a committed pointer names a missing snapshot"
    finally:
        store.close()
    assert_same_results(reference, out)


def test_poison_job_fails_the_run_with_its_reason_no_crash_loop(tmp_path) -> None:
    store_url = f"local:{tmp_path / 'store'}"
    os.environ["FEMDEM_WORKER_EXTRA_KINDS"] = str(HERE / "nan_kinds.py")
    try:
        host = BrokerHost("tcp://127.0.0.1:*", store_url, workers=2).__enter__()
    finally:
        del os.environ["FEMDEM_WORKER_EXTRA_KINDS"]
    try:
        host.broker.wait_for_workers(2, 120)
        pids = host.pool.pids()
        # a hang is bounded by the module's timeout (240 s); the attempts are counted below, not timed
        with pytest.raises(RuntimeError, match="non-finite") as info:
            execute(small_scene(), tmp_path / "run", workers=0, store_url=store_url,
                    broker_url=host.broker.frontend_url)
        assert "job" in str(info.value) and "failed" in str(info.value)
        assert host.pool.restarts == 0 and host.pool.pids() == pids  # the workers survived
        assert all(p.poll() is None for p in host.pool.processes)
        assert host.broker.stats().get("failed_error", 0) >= 1
        manifest = (tmp_path / "run" / "manifest.json").read_text()
        assert '"failed"' in manifest and "non-finite" in manifest
    finally:
        host.__exit__(None, None, None)


def test_health_file_is_touched_every_heartbeat(tmp_path) -> None:
    from femdem_protocol.broker import Broker

    health = tmp_path / "alive"
    with Broker() as broker:
        w = start_worker(broker.backend_url, f"local:{tmp_path / 'store'}", "--health-file", str(health),
                         "--insecure")  # the test's broker has no keys
        try:
            broker.wait_for_workers(1, 120)
            wait_until(health.exists, 60, "the health file")
            # refreshed again and again while the worker lives (two refreshes counted, heartbeat 1 s,
            # far inside the compose / k8s probe's 15 s): generous timeouts only bound a hang
            for _ in range(2):
                m0 = health.stat().st_mtime_ns
                wait_until(lambda: health.stat().st_mtime_ns > m0, 60, "a fresher health-file mtime")
            family = _descendants(w.pid)
        finally:
            w.kill()
            w.wait()
    # a dead worker must not refresh its health file: no process of it is left that could (the worker
    # and every process it started are gone; checked on the process table, not by waiting)
    assert not any(_alive(p) for p in family), family


def _descendants(pid: int) -> list[int]:
    """``pid`` and every process below it (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children.get(p, []))
    return out


def _alive(pid: int) -> bool:
    """True while process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def test_resume_drops_uncommitted_trials_of_later_steps(tmp_path) -> None:
    from femdem_macro.rve_setup import _drop_uncommitted
    from femdem_protocol.keys import snapshot_key

    store = open_store(f"local:{tmp_path / 's'}")
    keys = {s: [snapshot_key("r", g, s, "trial.ab") for g in range(2)] for s in range(4)}
    for ks in keys.values():
        for k in ks:
            store.put(k, k.encode())
    store.commit("r", dict(enumerate(keys[1])), 1)
    assert _drop_uncommitted(store, "r", 1) == 4
    assert all(store.exists(k) for s in (0, 1) for k in keys[s])
    assert not any(store.exists(k) for s in (2, 3) for k in keys[s])
    assert store.verify() == {}
    store.close()


def test_repeated_job_in_another_process_writes_the_same_trial_bytes(tmp_path) -> None:
    """What lets a resumed run redo jobs whose trials an interrupted run already wrote: the trial key
    is content-addressed (input key + dF) and the DEM is deterministic, so the second put of the key
    by another process is a no-op instead of an ImmutableKeyError."""
    import numpy as np

    from femdem_macro.service import BrokerClient
    from femdem_protocol.keys import input_digest, snapshot_key, trial_key
    from femdem_protocol.messages import Job
    from femdem_rve.from_scene import params_from_scene, params_to_dict, prepare_from_scene
    from femdem_rve.snapshot import encode
    from femdem_rve.worker.kinds import JobContext, run_dem

    scene = small_scene()
    store_url = f"local:{tmp_path / 'store'}"
    store = open_store(store_url)
    state, _ = prepare_from_scene(scene)
    in_key = snapshot_key("rep", 0, 0, "init")
    store.put(in_key, encode(state))
    dF = np.array([[1e-4, 2e-5], [0.0, -3e-4]])
    trial = trial_key("rep", 0, 1, input_digest(in_key, dF))
    params = params_to_dict(params_from_scene(scene))
    job = Job(id="rep:1", kind="dem", run="rep", gp=0, step=1, snapshot_key=in_key, trial_key=trial,
              params=params, dF=dF[None])
    first = run_dem(job, JobContext(store=store, worker="this-process"))  # the interrupted run's job
    bytes_first = store.get(trial)
    with BrokerHost("tcp://127.0.0.1:*", store_url, workers=1) as host:
        host.broker.wait_for_workers(1, 120)
        with BrokerClient(host.broker.frontend_url) as client:
            (again,) = client.map([Job(kind="dem", run="rep", gp=0, step=1, snapshot_key=in_key,
                                       trial_key=trial, params=params, dF=dF[None])])  # the resumed run's
    assert again.worker != first.worker
    assert again.trial_key == first.trial_key == trial
    assert np.array_equal(again.P, first.P) and store.get(trial) == bytes_first
    store.close()
