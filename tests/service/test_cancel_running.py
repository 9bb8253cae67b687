"""Cancel reaches a running DEM job (issue 20, item 4): the worker's DEM loop asks between batches
of steps, so a cancelled job of 10^7 steps (minutes of work) stops and the worker serves the next
job; a worker told to stop hands its running job back and exits once its grace period is over.

The jobs are real ``dem`` jobs on a 400-disc lattice (no fakes); the waits are generous timeouts
that fail loudly, far below what the cancelled job would take to finish (10^7 steps of 400 discs).
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from femdem_macro.service import BrokerClient
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_macro.service.client import MapCancelled
from femdem_protocol import keys as K
from femdem_protocol.messages import Job
from femdem_protocol.store import open_store

LONG_STEPS = 10_000_000


def _lattice_snapshot():
    from femdem_rve.packing import build_contacts, make_state
    from femdem_rve.params import DemParams
    from femdem_rve.snapshot import encode

    p = DemParams(E=1e8, friction_deg=30.0, fixed_steps=LONG_STEPS, strain_per_step=1e-4)
    n_side, r = 20, 1e-3
    g = (np.arange(n_side) + 0.5) / n_side
    s = np.array([[x, y] for x in g for y in g])
    st = make_state(np.full(n_side * n_side, r), s, np.eye(2) * n_side * 2 * r * 0.999, p)
    build_contacts(st)
    return p, encode(st)


def _job(job_id: str, params, snap_key: str, fixed_steps: int) -> Job:
    d = {**dataclasses.asdict(params), "fixed_steps": fixed_steps}
    return Job(id=job_id, kind="dem", run="r", gp=0, step=1, snapshot_key=snap_key, trial_key=None,
               dF=np.diag([-1e-5, 0.0])[None], params=d, mode="fixed", timeout_s=3600.0)


def _wait(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)


@pytest.fixture
def store_and_snapshot(tmp_path):
    params, blob = _lattice_snapshot()
    url = f"local:{tmp_path / 'store'}"
    store = open_store(url)
    key = K.snapshot_key("r", 0, 0, "init")
    store.put(key, blob)
    return url, store, params, key


def test_cancel_stops_a_running_dem_job(store_and_snapshot) -> None:
    from femdem_rve.worker import Worker, WorkerConfig

    url, store, params, key = store_and_snapshot
    with Broker(config=BrokerConfig(heartbeat_s=0.2)) as broker:
        worker = Worker(WorkerConfig(broker.backend_url, heartbeat_s=0.2, threads=1, prefetch=0), store)
        wt = threading.Thread(target=worker.run, daemon=True)
        wt.start()
        broker.wait_for_workers(1)
        cancel = threading.Event()
        outcome: dict = {}

        def run_map() -> None:
            with BrokerClient(broker.frontend_url) as client:
                try:
                    client.map([_job("long", params, key, LONG_STEPS)], cancel=cancel)
                    outcome["result"] = "finished"
                except MapCancelled as exc:
                    outcome["result"] = exc

        mt = threading.Thread(target=run_map, daemon=True)
        mt.start()
        _wait(lambda: "long" in worker.running, 60, "the long job to start on the worker")
        cancel.set()
        mt.join(30)
        assert isinstance(outcome.get("result"), MapCancelled), outcome
        # the worker's DEM loop stops at its next batch; the job leaves the worker
        _wait(lambda: not worker.running, 60, "the cancelled job to stop (10^7 steps would take minutes)")
        assert worker.stats["jobs_failed"] == 1  # it ended by StepsCancelled, reported as a failure
        with BrokerClient(broker.frontend_url) as client:  # the worker serves the next job
            (res,) = client.map([_job("short", params, key, 10)], timeout_s=120)
        assert np.isfinite(res.P).all()
        worker.request_stop()
        wt.join(30)
        assert not wt.is_alive()


def test_sigterm_stops_a_worker_within_its_grace_period(store_and_snapshot, tmp_path) -> None:
    url, store, params, key = store_and_snapshot
    with Broker(config=BrokerConfig(heartbeat_s=0.2)) as broker:
        cmd = [sys.executable, "-m", "femdem_rve.worker", "--broker", broker.backend_url, "--store", url,
               "--health-file", "", "--no-warmup", "--heartbeat-s", "0.2", "--grace-s", "1", "--insecure"]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stderr=open(tmp_path / "worker.log", "w"))
        try:
            broker.wait_for_workers(1, timeout_s=120)
            client = BrokerClient(broker.frontend_url)
            done = threading.Event()

            def run_map() -> None:
                try:
                    client.map([_job("long", params, key, LONG_STEPS)], timeout_s=600)
                except Exception:  # the job is handed back, then nobody serves it: not the point here
                    pass
                done.set()

            threading.Thread(target=run_map, daemon=True).start()
            _wait(lambda: any(w["in_flight"] for w in broker.workers()), 60, "the job to be dispatched")
            time.sleep(0.5)  # let the job start its DEM loop (a stop before it starts hands it back too)
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(timeout=60)  # grace 1 s + one batch of DEM steps; the job alone takes minutes
            assert rc == 0, (tmp_path / "worker.log").read_text()[-2000:]
            _wait(lambda: broker.stats().get("handed_back", 0) >= 1, 30, "the running job to be handed back")
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
