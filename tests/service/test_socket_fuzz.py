"""Property: the broker, the worker and the client survive any byte sequence on their sockets.

Real ZeroMQ sockets on loopback, real broker thread, real worker loop, real client. Hypothesis
draws hostile multipart messages (``wire_strategies.frame_lists``: random bytes, random msgpack
structures, mutated envelopes and fields, huge declared shapes, wrong dtypes, truncated and extra
frames, batches with one broken message) and sends them; afterwards each component must still
serve: no handler error, no loop restart, and real work completes (a worker process registers and
a batch of jobs comes back with the right answers; the fuzzed worker answers a good job; the
fuzzed client gets its result).
"""
from __future__ import annotations

import socket
import threading
import time
import uuid

import msgpack
import numpy as np
import pytest
import zmq
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from femdem_macro.service import BrokerClient, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol.messages import Error, Heartbeat, Job, Ready, Result
from femdem_protocol.wire import decode_many, encode
from femdem_rve.worker import Worker, WorkerConfig

from run_helpers import probe, wait_until
from wire_strategies import frame_lists

pytestmark = pytest.mark.timeout(300)

HB = 0.2
CFG = BrokerConfig(heartbeat_s=HB, liveness=3, max_attempts=3, client_timeout_s=2.0)
FUZZ = dict(deadline=None, database=None,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
N_BROKER, N_WORKER, N_CLIENT = 1500, 600, 300
messages = st.lists(frame_lists(), min_size=1, max_size=6)


def _probe(sock: zmq.Socket, timeout_s: float = 30.0) -> None:
    """The peer answers a probe with 'unknown_op': its loop has handled all that came before."""
    assert probe(sock, timeout_s).code == "unknown_op"


def _dealer(ctx: zmq.Context, url: str) -> zmq.Socket:
    s = ctx.socket(zmq.DEALER)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.IDENTITY, f"fuzz-{uuid.uuid4().hex[:8]}".encode())
    s.connect(url)
    return s


def _send(sock: zmq.Socket, frames: list[bytes]) -> None:
    sock.send_multipart(frames or [b""])  # a DEALER cannot send zero frames


def _raw_tcp(url: str, data: bytes) -> None:
    """``data`` on a plain TCP connection (not ZMTP) to ``url``."""
    host, port = url.removeprefix("tcp://").rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=5) as s:
        try:
            s.sendall(data)
        except OSError:
            pass  # libzmq may close the connection at once: that is the point


def test_broker_survives_fuzzing_then_serves_a_batch(tmp_path):
    ctx = zmq.Context.instance()
    broker = Broker(config=CFG, max_message_bytes=64 * 1024).start()
    front, back = _dealer(ctx, broker.frontend_url), _dealer(ctx, broker.backend_url)
    sent = {"n": 0, "t": time.perf_counter()}

    @settings(max_examples=N_BROKER, **FUZZ)
    @given(messages, st.sampled_from(["frontend", "backend", "raw"]), st.binary(max_size=256))
    def fuzz(batch, where, raw):
        if where == "raw":
            _raw_tcp(broker.backend_url, raw)
            return
        sock = front if where == "frontend" else back
        for frames in batch:
            _send(sock, frames)
            sent["n"] += 1

    try:
        fuzz()
        _probe(front)
        _probe(back)
        elapsed = time.perf_counter() - sent["t"]
        stats = broker.stats()
        print(f"broker fuzz: {N_BROKER} examples, {sent['n']} messages in {elapsed:.1f} s; "
              f"rejected {stats.get('rejected_messages', 0)}; stats {dict(sorted(stats.items()))}")
        assert broker.alive
        assert stats.get("handler_errors", 0) == 0 and stats.get("loop_restarts", 0) == 0
        assert stats["rejected_messages"] > N_BROKER // 4  # the inputs were mostly hostile
        front.close(0)
        back.close(0)
        # the fuzzers' fake workers expire (3 heartbeats); then a real worker process serves a batch
        wait_until(lambda: broker.worker_count() == 0, 30, "the fake workers to expire")
        with LocalPool(1, broker.backend_url, None, worker_args=["--heartbeat-s", str(HB), "--no-warmup"]), \
                BrokerClient(broker.frontend_url, heartbeat_s=HB) as client:
            broker.wait_for_workers(1, 60)
            jobs = [Job(kind="noop", run="after-fuzz", dF=np.full((1, 2, 2), float(i))) for i in range(20)]
            results = client.map(jobs, timeout_s=60)
        assert [r.P[0, 0, 0] for r in results] == [float(i) for i in range(20)]  # noop echoes dF
        assert broker.alive and broker.stats().get("handler_errors", 0) == 0
    finally:
        front.close(0)
        back.close(0)
        broker.stop()


def test_issue_20_fatal_messages_leave_a_real_broker_serving():
    """The inputs that stopped the broker for good (issue 20), one after the other on a real
    broker: each gets an Error naming its path, and a worker process then serves a batch."""
    ctx = zmq.Context.instance()
    v = {"v": [2, 0], "id": ""}
    bad = [
        {**v, "op": [1]},                                        # unhashable op (list)
        {**v, "op": {"a": 1}},                                   # unhashable op (map)
        {**v, "op": "result", "id": "x", "f": None},             # f nil in a result
        {**v, "op": "ready", "f": None},                         # f nil in a ready
    ]
    with Broker(config=CFG) as broker:
        front, back = _dealer(ctx, broker.frontend_url), _dealer(ctx, broker.backend_url)
        try:
            for header in bad:
                back.send_multipart([msgpack.packb(header, use_bin_type=True)])
            back.send_multipart(encode(Ready(worker="w", capacity=1)))  # a Ready, then a handback of a list
            back.send_multipart([msgpack.packb({**v, "op": "disconnect", "f": {"handback": [["x"]], "final": True}})])
            front.send_multipart([msgpack.packb({**v, "op": [1]})])
            paths = []
            deadline = time.monotonic() + 30
            while len(paths) < 5 and time.monotonic() < deadline:
                if back.poll(100):
                    paths += [m.message for m, _ in decode_many(back.recv_multipart()) if isinstance(m, Error)]
            assert len(paths) == 5, paths
            assert "'op' missing or not a str" in paths[0] and "'op' missing or not a str" in paths[1]
            assert "'f' must be a map" in paths[2] and "'f' must be a map" in paths[3]
            assert "handback" in paths[4] and "element 0 must be str" in paths[4]
            _probe(front)
            stats = broker.stats()
            assert stats["rejected_messages"] == 7 and stats.get("handler_errors", 0) == 0  # 6 + the probe
        finally:
            front.close(0)
            back.close(0)
        wait_until(lambda: broker.worker_count() == 0, 30, "the fake worker to expire")
        with LocalPool(1, broker.backend_url, None, worker_args=["--heartbeat-s", str(HB), "--no-warmup"]), \
                BrokerClient(broker.frontend_url, heartbeat_s=HB) as client:
            broker.wait_for_workers(1, 60)
            assert [r.P[0, 0, 0] for r in client.map([Job(kind="noop", dF=np.eye(2)[None] * k) for k in range(4)])] == \
                [0.0, 1.0, 2.0, 3.0]
        assert broker.alive


class _FakeBroker:
    """A ROUTER standing in for the broker: it learns the worker's identity from its Ready."""

    def __init__(self, ctx: zmq.Context) -> None:
        self.sock = ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        port = self.sock.bind_to_random_port("tcp://127.0.0.1")
        self.url = f"tcp://127.0.0.1:{port}"
        self.wid: bytes | None = None
        self.ready_wid: bytes | None = None  # the identity of the newest Ready
        self.replies: list = []

    def drain(self, wait_s: float = 0.0) -> None:
        while self.sock.poll(wait_s * 1000):
            wait_s = 0.0
            msg = self.sock.recv_multipart()
            self.wid = msg[0]
            for m, _ in decode_many(msg[1:]):
                self.replies.append(m)
                if isinstance(m, Ready):
                    self.ready_wid = msg[0]

    def serve_until(self, frames: list[bytes], predicate, timeout_s: float, what: str):
        """Send ``frames`` to the worker of the newest Ready and heartbeat it, as a broker does, until
        ``predicate`` holds for a reply; send again if the worker registers anew meanwhile (after a
        reconnection it has a new identity, and a job sent to the old one is dropped by ROUTER)."""
        deadline = time.monotonic() + timeout_s
        sent_to = None
        while time.monotonic() < deadline:
            if self.ready_wid is not None and self.ready_wid != sent_to:
                sent_to = self.ready_wid
                self.sock.send_multipart([sent_to, *frames])
            if sent_to is not None:
                self.sock.send_multipart([sent_to, *encode(Heartbeat())])
            self.drain(0.1)
            found = [m for m in self.replies if predicate(m)]
            if found:
                return found[0]
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

    def wait_for(self, predicate, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.drain(0.1)
            found = [m for m in self.replies if predicate(m)]
            if found:
                return found[0]
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

    def send(self, frames: list[bytes]) -> None:
        self.sock.send_multipart([self.wid, *(frames or [b""])])


def test_worker_survives_fuzzing_then_serves_a_job():
    ctx = zmq.Context.instance()
    fake = _FakeBroker(ctx)
    worker = Worker(WorkerConfig(fake.url, heartbeat_s=0.25, liveness=4, max_message_bytes=64 * 1024, prefetch=1))
    t = threading.Thread(target=worker.run, name="fuzzed-worker", daemon=True)
    t.start()
    try:
        fake.wait_for(lambda m: isinstance(m, Ready), 30, "the worker's Ready")
        t0 = time.perf_counter()

        @settings(max_examples=N_WORKER, **FUZZ)
        @given(messages)
        def fuzz(batch):
            for frames in batch:
                fake.send(frames)
            fake.drain()

        fuzz()
        # a frame over the worker's ZMQ_MAXMSGSIZE (64 KiB + 1 MiB): libzmq drops the connection for
        # good (a protocol error); the worker finds the broker silent and reconnects (a new socket)
        reconnects = worker.stats["reconnects"]
        fake.send([b"\0" * (2 << 20)])
        fake.replies.clear()
        # (a Ready the worker sent before, for a fuzzed Disconnect, may still be on its way: wait for
        # the one of the reconnection)
        fake.wait_for(lambda m: isinstance(m, Ready) and worker.stats["reconnects"] > reconnects, 30,
                      "the worker's Ready after reconnecting")
        good = encode(Job(id="good", kind="noop", dF=np.full((1, 2, 2), 7.0)))
        result = fake.serve_until(good, lambda m: isinstance(m, Result) and m.id == "good", 30, "the good job's result")
        print(f"worker fuzz: {N_WORKER} examples in {time.perf_counter() - t0:.1f} s; stats {worker.stats}")
        assert result.P.tolist() == [[[7.0, 7.0], [7.0, 7.0]]]
        assert t.is_alive() and worker.stats["handler_errors"] == 0
        assert worker.stats["rejected_messages"] > N_WORKER // 4
    finally:
        worker.request_stop()
        t.join(15)
        fake.sock.close(0)


def test_client_survives_fuzzed_replies():
    ctx = zmq.Context.instance()
    fake = _FakeBroker(ctx)
    client = BrokerClient(fake.url, heartbeat_s=5.0, broker_timeout_s=30.0, first_yield_s=0.0)
    answered = {"n": 0}
    t0 = time.perf_counter()
    try:
        @settings(max_examples=N_CLIENT, **FUZZ)
        @given(messages)
        def fuzz(batch):
            job = Job(kind="noop", dF=np.eye(2)[None])
            out: dict = {}

            def call():
                out["results"] = client.map([job], timeout_s=30)

            caller = threading.Thread(target=call)
            caller.start()
            msg = fake.sock.recv_multipart()  # the job
            fake.wid = msg[0]
            job_id = [m for m, _ in decode_many(msg[1:]) if isinstance(m, Job)][0].id
            for frames in batch:
                fake.send(frames)
            fake.send(encode(Result(id=job_id, P=np.eye(2)[None] * 3.0)))
            caller.join(30)
            assert not caller.is_alive() and out["results"][0].P[0, 0, 0] == 3.0
            answered["n"] += 1
            fake.drain()  # pings

        fuzz()
        print(f"client fuzz: {answered['n']} calls in {time.perf_counter() - t0:.1f} s; stats {client.stats}")
        assert answered["n"] == N_CLIENT and client.stats["rejected_messages"] > N_CLIENT // 4
    finally:
        client.close()
        fake.sock.close(0)
