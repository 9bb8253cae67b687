"""Broker + real worker processes on loopback: map, bad messages, kill -9, late duplicates,
poison jobs, busy heartbeats, timeouts, cancel and SIGTERM hand-back."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zmq

from femdem_macro.service import BrokerClient, JobsFailed, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol import keys as K
from femdem_protocol.messages import Error, Failure, Heartbeat, Job, Ready, Result
from femdem_protocol.store import open_store
from femdem_protocol.wire import decode, encode
from femdem_rve.worker import Worker, WorkerConfig

from ready_helpers import free_port

HB = 0.2
CFG = BrokerConfig(heartbeat_s=HB, liveness=3, max_attempts=3)
WORKER_ARGS = ["--heartbeat-s", str(HB), "--no-warmup", "--grace-s", "10"]
CRASH_KINDS = str(Path(__file__).with_name("crash_kinds.py"))

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def broker():
    b = Broker(config=CFG, max_message_bytes=256 * 1024).start()
    yield b
    b.stop()


def sleep_jobs(n, sleep_s, run="r", **kw):
    return [Job(kind="noop", run=run, params={"sleep_s": sleep_s}, dF=np.full((1, 2, 2), float(i)), **kw)
            for i in range(n)]


def wait_until(cond, timeout_s=30.0, what="condition"):
    """Poll ``cond`` (an event, a counter); a generous ``timeout_s`` [s] only bounds a hang, loudly."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)


def started_jobs(n, sleep_s, folder, run="r"):
    """``n`` noop jobs sleeping ``sleep_s`` [s], job i creating ``folder/started-i`` when it starts
    (the worker's own signal that the job runs: an event instead of a timer)."""
    return [Job(kind="noop", run=run, params={"sleep_s": sleep_s, "started_file": str(folder / f"started-{i}")},
                dF=np.full((1, 2, 2), float(i))) for i in range(n)]


def when_started(folder, n, action, *args, **kwargs):
    """Run ``action(*args, **kwargs)`` in a thread once ``n`` jobs of :func:`started_jobs` have started."""
    def go():
        wait_until(lambda: len(list(folder.glob("started-*"))) >= n, what=f"{n} started jobs")
        action(*args, **kwargs)

    t = threading.Thread(target=go, daemon=True)
    t.start()
    return t


def test_map_in_order_with_store(broker, tmp_path):
    url = f"local:{tmp_path / 's'}"
    store = open_store(url)
    for g in range(6):
        store.put(K.snapshot_key("r", g, 0, "init"), b"snap-%d" % g)
    with LocalPool(2, broker.backend_url, url, worker_args=WORKER_ARGS):
        broker.wait_for_workers(2)
        jobs = [Job(kind="noop", run="r", gp=g, step=1, snapshot_key=K.snapshot_key("r", g, 0, "init"),
                    trial_key=K.snapshot_key("r", g, 1, "it0.base"), dF=np.eye(2)[None] * g) for g in range(6)]
        with BrokerClient(broker.frontend_url) as client:
            results = client.map(jobs)
    assert [r.P[0, 0, 0] for r in results] == [0, 1, 2, 3, 4, 5]
    for g, r in enumerate(results):
        assert r.trial_key == K.snapshot_key("r", g, 1, "it0.base")
        assert store.get(r.trial_key) == b"snap-%d" % g
    store.commit("r", {g: r.trial_key for g, r in enumerate(results)}, 1)
    assert store.verify("r") == {}


@pytest.mark.redis
def test_map_with_redis_store(broker, redis_server):
    store = open_store(redis_server.url)
    store.put(K.snapshot_key("r", 0, 0, "init"), b"x" * 50_000)
    with LocalPool(1, broker.backend_url, redis_server.url, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1)
        with BrokerClient(broker.frontend_url) as client:
            (r,) = client.map([Job(kind="noop", snapshot_key=K.snapshot_key("r", 0, 0, "init"),
                                   trial_key=K.snapshot_key("r", 0, 1, "it0.base"))])
    assert store.get(r.trial_key) == b"x" * 50_000


def _raw(ctx, url):
    s = ctx.socket(zmq.DEALER)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(url)
    return s


def _expect_error(sock, code):
    assert sock.poll(3000), "no reply"
    msg = decode(sock.recv_multipart())
    assert isinstance(msg, Error) and msg.code == code, msg
    return msg


def _bad_messages():
    job = [bytes(f) for f in encode(Job(id="x:1", dF=np.eye(2)[None]))]
    h = msgpack.unpackb(job[0])
    return [
        ([b"\xc1garbage"], "malformed"),
        ([msgpack.packb(dict(h, v=[3, 0])), *job[1:]], "version"),
        ([msgpack.packb(dict(h, op="nuke")), *job[1:]], "unknown_op"),
        (job[:1], "malformed"),  # array frame missing: truncated
        ([job[0], b"\x00" * 7], "malformed"),  # wrong array byte length
        (encode(Job(id="x:2", data=b"z" * 300_000)), "oversized"),
    ]


def test_bad_messages_to_broker_get_error_replies(broker):
    ctx = zmq.Context.instance()
    with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1)
        client = _raw(ctx, broker.frontend_url)
        fake_worker = _raw(ctx, broker.backend_url)
        for frames, code in _bad_messages():
            client.send_multipart(frames)
            _expect_error(client, code)
            fake_worker.send_multipart(frames)
            _expect_error(fake_worker, code)
        client.send_multipart(encode(Ready(worker="not a client")))
        _expect_error(client, "unexpected")
        client.send_multipart(encode(Job(id="")))
        _expect_error(client, "malformed")
        # both keep serving
        with BrokerClient(broker.frontend_url) as good:
            assert good.map([Job(kind="noop", dF=np.eye(2)[None])])[0].P[0, 1, 1] == 1.0
        client.close()
        fake_worker.close()
    assert broker.stats()["rejected_messages"] >= 14


def test_job_with_a_malformed_field_fails_naming_it_and_the_worker_keeps_serving(broker):
    # the broker routes on the envelope and the fields it needs; the worker checks the rest
    with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS), \
            BrokerClient(broker.frontend_url) as client:
        broker.wait_for_workers(1)
        bad, good = client.map([Job(kind="noop", gp="x"), Job(kind="noop", dF=np.eye(2)[None] * 2)],
                               raise_on_failure=False)
        assert isinstance(bad, Failure) and bad.code == "malformed" and "'gp'" in bad.error, bad
        # failed at once: on its first attempt, not after retries or timeouts (counters, not a clock)
        assert bad.attempts == 1, bad
        assert broker.stats().get("redispatched", 0) == 0 and broker.stats().get("timeouts", 0) == 0
        assert isinstance(good, Result) and good.P[0, 0, 0] == 2.0
        assert client.map([Job(kind="noop", dF=np.eye(2)[None])])[0].P[0, 1, 1] == 1.0
    assert broker.stats()["failed_malformed"] == 1


def test_malformed_result_fails_its_job_at_the_client(broker):
    ctx = zmq.Context.instance()
    fake = _raw(ctx, broker.backend_url)
    try:
        fake.send_multipart(encode(Ready(worker="liar", capacity=1)))
        broker.wait_for_workers(1)

        def answer():  # answers the one job with a result whose 'info' is not a map
            while fake.poll(5000):
                msg = decode(fake.recv_multipart())
                if isinstance(msg, Job):
                    frames = encode(Result(id=msg.id, P=np.eye(2)))
                    h = msgpack.unpackb(frames[0])
                    h["f"]["info"] = "not a map"
                    fake.send_multipart([msgpack.packb(h), *frames[1:]])
                    fake.send_multipart(encode(Heartbeat()))  # alive after it: the broker forwards it
                    return

        t = threading.Thread(target=answer)
        t.start()
        with BrokerClient(broker.frontend_url) as client:
            (r,) = client.map([Job(kind="noop")], raise_on_failure=False, timeout_s=10)
        t.join(5)
        assert isinstance(r, Failure) and r.code == "malformed", r
        assert "malformed answer" in r.error and "'info'" in r.error
    finally:
        fake.close()


def test_bad_messages_to_worker_get_error_replies():
    ctx = zmq.Context.instance()
    router = ctx.socket(zmq.ROUTER)
    router.setsockopt(zmq.LINGER, 0)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    worker = Worker(WorkerConfig(f"tcp://127.0.0.1:{port}", heartbeat_s=HB, max_message_bytes=256 * 1024))
    t = threading.Thread(target=worker.run, daemon=True)
    t.start()
    try:
        assert router.poll(5000)
        wid, *frames = router.recv_multipart()
        assert isinstance(decode(frames), Ready)

        def recv_non_heartbeat():
            while True:
                assert router.poll(3000), "worker did not answer"
                _, *frames = router.recv_multipart()
                msg = decode(frames)
                if not isinstance(msg, Heartbeat):
                    return msg

        for frames, code in _bad_messages():
            router.send_multipart([wid, *frames])
            msg = recv_non_heartbeat()
            assert isinstance(msg, Error) and msg.code == code, (code, msg)
        router.send_multipart([wid, *encode(Job(id="ok:1", kind="noop", dF=np.eye(2)[None] * 3))])
        msg = recv_non_heartbeat()
        assert isinstance(msg, Result) and msg.id == "ok:1" and msg.P[0, 0, 0] == 3.0
        router.send_multipart([wid, *encode(Job(id="ok:2", kind="no_such_kind"))])
        msg = recv_non_heartbeat()
        assert msg.op == "failure" and msg.code == "unknown_kind"
        assert worker.stats["rejected_messages"] == len(_bad_messages())
    finally:
        worker.request_stop()
        t.join(5)
        router.close()


def test_kill9_mid_job_redispatched_same_result(broker, tmp_path):
    with LocalPool(2, broker.backend_url, None, worker_args=[*WORKER_ARGS, "--prefetch", "0"]) as pool:
        broker.wait_for_workers(2)
        jobs = started_jobs(2, 2.0, tmp_path)
        expected = [j.dF for j in jobs]
        when_started(tmp_path, 2, pool.kill, 0, signal.SIGKILL)  # both jobs run: worker 0 dies mid-job
        with BrokerClient(broker.frontend_url) as client:
            results = client.map(jobs)
    assert all(np.array_equal(r.P, e) for r, e in zip(results, expected))
    stats = broker.stats()
    # a dead peer is found by the missing heartbeats or at once by a failed send (EHOSTUNREACH)
    assert stats.get("workers_expired", 0) + stats.get("workers_lost", 0) == 1
    assert stats["redispatched"] == 1
    assert any(r.attempt == 1 for r in results)


def test_late_duplicate_from_stopped_worker_dropped(broker, tmp_path):
    with LocalPool(2, broker.backend_url, None, worker_args=[*WORKER_ARGS, "--prefetch", "0"]) as pool:
        broker.wait_for_workers(2)
        when_started(tmp_path, 2, pool.kill, 0, signal.SIGSTOP)  # mid-job: alive but silent
        with BrokerClient(broker.frontend_url) as client:
            results = client.map(started_jobs(2, 2.0, tmp_path))
            assert broker.stats()["workers_expired"] == 1
            pool.kill(0, signal.SIGCONT)  # it wakes up and sends its now-stale answer
            wait_until(lambda: broker.stats().get("duplicates_dropped", 0) >= 1, what="dropped duplicate")
            wait_until(lambda: broker.worker_count() == 2, what="re-registration")
            assert len(client.map(sleep_jobs(4, 0.0))) == 4
    assert [r.P[0, 0, 0] for r in results] == [0.0, 1.0]
    assert broker.stats()["done"] == 6


@pytest.mark.parametrize("position", [0, 2])
def test_poison_job_fails_after_bounded_attempts(broker, position):
    """A job that kills its worker is failed after max_attempts; jobs queued before or behind it on
    the same worker are not blamed (position 2: the poison job is prefetched behind others)."""
    env = {"FEMDEM_WORKER_EXTRA_KINDS": CRASH_KINDS}
    with LocalPool(2, broker.backend_url, None, worker_args=WORKER_ARGS, env=env, respawn=True) as pool:
        broker.wait_for_workers(2)
        jobs = sleep_jobs(5, 0.05)
        jobs.insert(position, Job(kind="crash"))
        with BrokerClient(broker.frontend_url) as client:
            with pytest.raises(JobsFailed) as info:
                client.map(jobs, timeout_s=40)
            assert list(info.value.failures) == [position]
            assert info.value.failures[position].code == "poison"
            # 3 attempts; 4 if the first death was blamed on a job whose answer died with the
            # worker (then both run alone afterwards and the blame is corrected)
            assert info.value.failures[position].attempts in (3, 4)
            good = [r for i, r in enumerate(info.value.results) if i != position]
            assert [r.P[0, 0, 0] for r in good] == [0, 1, 2, 3, 4]
            assert pool.restarts <= 4  # one per attempt, no crash loop
            broker.wait_for_workers(2)
            assert len(client.map(sleep_jobs(3, 0.0))) == 3


def test_garbage_dem_snapshot_fails_the_job_not_the_worker(broker, tmp_path):
    url = f"local:{tmp_path / 's'}"
    store = open_store(url)
    store.put("femdem:r:gp:0:step:0:init", b"\xff" * 100)
    with LocalPool(1, broker.backend_url, url, worker_args=WORKER_ARGS) as pool:
        broker.wait_for_workers(1)
        with BrokerClient(broker.frontend_url) as client:
            with pytest.raises(JobsFailed) as info:
                client.map([Job(kind="dem", snapshot_key="femdem:r:gp:0:step:0:init",
                                trial_key="femdem:r:gp:0:step:1:it0.base", dF=np.eye(2)[None] * 1e-3,
                                params={})])
            assert info.value.failures[0].code in ("error", "unavailable")
            assert pool.processes[0].poll() is None
            assert len(client.map(sleep_jobs(2, 0.0))) == 2
    assert not store.exists("femdem:r:gp:0:step:1:it0.base")


def test_busy_worker_keeps_heartbeating(broker):
    with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1)
        with BrokerClient(broker.frontend_url) as client:
            (r,) = client.map(sleep_jobs(1, 2.0))  # 2 s >> liveness 0.6 s
    assert r.info["sleep_s"] == 2.0 > 3 * CFG.heartbeat_s * CFG.liveness  # the worker's own report
    assert r.attempt == 0
    stats = broker.stats()
    assert stats.get("workers_expired", 0) == 0 and stats.get("redispatched", 0) == 0


def test_job_timeout_fails_after_max_attempts(broker):
    with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1)
        with BrokerClient(broker.frontend_url) as client:
            with pytest.raises(JobsFailed) as info:
                client.map(sleep_jobs(1, 3.0, timeout_s=0.4))
    assert info.value.failures[0].code == "timeout"
    assert broker.stats()["timeouts"] == 3


def test_cancel_run(broker, tmp_path):
    """A cancel sent once the run's first job runs fails every job of the run at once: the running one
    too (its result would be a Result), and none is done (a counter, not a clock)."""
    with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1)
        with BrokerClient(broker.frontend_url) as client:
            when_started(tmp_path, 1, client.cancel, run="doomed")
            with pytest.raises(JobsFailed) as info:
                client.map(started_jobs(3, 3.0, tmp_path, run="doomed"))
            assert broker.stats().get("done", 0) == 0
            assert {f.code for f in info.value.failures.values()} == {"cancelled"}
            assert len(info.value.failures) == 3
            assert len(client.map(sleep_jobs(2, 0.0))) == 2  # the broker serves on


def test_sigterm_hands_back_and_finishes(broker, tmp_path):
    with LocalPool(2, broker.backend_url, None, worker_args=[*WORKER_ARGS, "--prefetch", "1"]) as pool:
        broker.wait_for_workers(2)
        when_started(tmp_path, 2, pool.kill, 0, signal.SIGTERM)  # each worker runs one, holds one
        with BrokerClient(broker.frontend_url) as client:
            results = client.map(started_jobs(4, 0.8, tmp_path))
        assert pool.processes[0].wait(5) == 0
    assert [r.P[0, 0, 0] for r in results] == [0, 1, 2, 3]
    stats = broker.stats()
    assert stats["handed_back"] >= 1 and stats.get("workers_expired", 0) == 0
    assert stats.get("failed_poison", 0) == 0


def test_femdem_worker_command_serves_and_stops_on_sigterm(broker, tmp_path):
    import shutil
    import subprocess
    import sys

    exe = shutil.which("femdem", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("femdem console script not installed")
    proc = subprocess.Popen([exe, "worker", "--broker", broker.backend_url, "--store",
                             f"local:{tmp_path / 's'}", "--insecure"])  # the fixture's broker has no keys
    try:
        broker.wait_for_workers(1, timeout_s=50)  # after warming up the DEM kernels
        with BrokerClient(broker.frontend_url) as client:
            assert client.map(sleep_jobs(2, 0.0))[1].P[0, 0, 0] == 1.0
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
        wait_until(lambda: broker.worker_count() == 0, what="final disconnect")
    finally:
        if proc.poll() is None:
            proc.kill()


def _alive(pid):
    """True while process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def test_local_workers_stop_when_their_driver_dies():
    """A driver killed with SIGKILL cannot stop its LocalPool: its workers notice that their parent
    is gone (--parent-pid) and stop by themselves instead of reconnecting forever."""
    code = ("import time; from femdem_macro.service import LocalPool; from femdem_protocol.broker import Broker; b = Broker().start(); "
            f"p = LocalPool(2, b.backend_url, None, worker_args={WORKER_ARGS!r}).start(); "
            "b.wait_for_workers(2, 30); print(*p.pids(), flush=True); time.sleep(120)")
    driver = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(x) for x in driver.stdout.readline().split()]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
        driver.kill()
        driver.wait(10)
        wait_until(lambda: not any(_alive(p) for p in pids), timeout_s=15.0, what="orphaned workers to stop")
    finally:
        driver.kill()
        driver.stdout.close()


def test_ipc_endpoints_embedded_mode(tmp_path):
    import uuid

    base = f"ipc:///tmp/femdem-test-{uuid.uuid4().hex[:8]}"
    with Broker(f"{base}-front", f"{base}-back", config=CFG) as b, \
            LocalPool(1, b.backend_url, None, worker_args=WORKER_ARGS):
        b.wait_for_workers(1)
        with BrokerClient(b.frontend_url) as client:
            assert len(client.map(sleep_jobs(3, 0.0))) == 3


def test_worker_reconnects_to_a_restarted_broker():
    port = free_port()
    # The first broker has a context of its own: closing a socket releases its port only when
    # libzmq's I/O thread gets to it, and terminating the context waits for exactly that (in the
    # full suite a shared context's close had not released the port 10 s later, twice).
    ctx1 = zmq.Context()
    b1 = Broker("tcp://127.0.0.1:*", f"tcp://127.0.0.1:{port}", config=CFG, context=ctx1).start()
    with LocalPool(1, b1.backend_url, None, worker_args=WORKER_ARGS):
        b1.wait_for_workers(1)
        b1.stop()
        ctx1.term()
        b2 = Broker("tcp://127.0.0.1:*", f"tcp://127.0.0.1:{port}", config=CFG).start()
        try:
            b2.wait_for_workers(1, timeout_s=15)  # the worker noticed the silence and reconnected
            with BrokerClient(b2.frontend_url) as client:
                assert len(client.map(sleep_jobs(2, 0.0))) == 2
        finally:
            b2.stop()


def test_client_reports_a_silent_broker():
    from femdem_macro.service import BrokerUnavailable

    b = Broker(config=CFG)  # bound, but its loop never runs: nothing answers
    try:
        with BrokerClient(b.frontend_url, heartbeat_s=0.1, broker_timeout_s=0.5) as client:
            box = {}

            def call():
                try:
                    client.map(sleep_jobs(2, 0.0))
                except BaseException as exc:  # noqa: BLE001 - reported below
                    box["error"] = exc

            t = threading.Thread(target=call, daemon=True)
            t.start()
            t.join(30.0)                    # a generous bound on a hang, not a speed goal
            if t.is_alive():
                pytest.fail("the client kept waiting on a silent broker (30 s, broker_timeout_s = 0.5)")
            assert isinstance(box.get("error"), BrokerUnavailable) and "silent" in str(box["error"]), box
    finally:
        b.frontend.close(0)
        b.backend.close(0)


def test_sigterm_grace_over_hands_back_the_running_job(broker, tmp_path):
    args = ["--heartbeat-s", str(HB), "--no-warmup", "--prefetch", "0"]
    with LocalPool(1, broker.backend_url, None, worker_args=[*args, "--grace-s", "0.3"]) as quick_stop, \
            LocalPool(1, broker.backend_url, None, worker_args=[*args, "--grace-s", "10"]):
        broker.wait_for_workers(2)
        when_started(tmp_path, 2, quick_stop.kill, 0, signal.SIGTERM)  # its job runs; 3 s > grace 0.3 s
        with BrokerClient(broker.frontend_url) as client:
            results = client.map(started_jobs(2, 3.0, tmp_path))
        assert quick_stop.processes[0].wait(5) == 0
    assert [r.P[0, 0, 0] for r in results] == [0, 1]
    stats = broker.stats()
    assert stats["handed_back"] == 1 and stats.get("failed_poison", 0) == 0
    assert stats.get("workers_expired", 0) == 0


def test_embedded_service(tmp_path):
    from femdem_macro.service import EmbeddedService

    with EmbeddedService(2, f"local:{tmp_path / 's'}", config=CFG, worker_args=WORKER_ARGS) as svc:
        assert svc.broker.frontend_url.startswith("inproc://")
        results = svc.client.map(sleep_jobs(4, 0.0))
        assert len({r.worker for r in results}) >= 1 and svc.broker.worker_count() == 2
