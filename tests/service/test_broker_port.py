"""The broker port's limits and authentication (issue 20, item 7), on real sockets and processes.

* a rogue peer advertising ``capacity=100000`` that only heartbeats gets at most ``max_capacity``
  jobs, loses them when its lease expires, and the batch completes on a real worker;
* a frame over ``ZMQ_MAXMSGSIZE`` disconnects its sender before the broker allocates it (the
  standalone broker process' peak RSS does not grow by the frame's size); a multipart message over
  ``max_message_bytes`` made of small frames is refused with an ``oversized`` Error;
* CurveZMQ: a worker with a key the broker does not know, or without CURVE, never registers and gets
  no job; with the right key (ephemeral, or from ``femdem keys`` files) it serves the batch.
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zmq
import zmq.utils.monitor

from femdem_macro.service import BrokerClient, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol import curve
from femdem_protocol.messages import Disconnect, Error, Heartbeat, Job, Ready
from femdem_protocol.wire import decode_many, encode

from run_helpers import free_port, probe, wait_until

pytestmark = pytest.mark.timeout(180)

HB = 0.2
WORKER_ARGS = ["--heartbeat-s", str(HB), "--no-warmup"]


def noop_jobs(n: int, run: str = "r", **kw) -> list[Job]:
    return [Job(kind="noop", run=run, dF=np.full((1, 2, 2), float(i)), **kw) for i in range(n)]


class Rogue(threading.Thread):
    """A DEALER that registers with ``capacity`` and then only heartbeats; counts what it gets."""

    def __init__(self, url: str, capacity: int) -> None:
        super().__init__(daemon=True, name="rogue")
        self.url, self.capacity = url, capacity
        self.jobs: list[str] = []
        self.disconnects: list[str] = []
        self.registered = threading.Event()
        self.halt = threading.Event()

    def run(self) -> None:
        s = zmq.Context.instance().socket(zmq.DEALER)
        s.setsockopt(zmq.LINGER, 0)
        s.connect(self.url)
        s.send_multipart(encode(Ready(worker="rogue", capacity=self.capacity, threads=1, kinds=["noop"])))
        self.registered.set()
        try:
            while not self.halt.is_set():
                s.send_multipart(encode(Heartbeat()))
                if s.poll(HB * 500):
                    for msg, _ in decode_many(s.recv_multipart()):
                        if isinstance(msg, Job):
                            self.jobs.append(msg.id)
                        elif isinstance(msg, Disconnect):
                            self.disconnects.append(msg.reason)
        finally:
            s.close(0)


def test_rogue_capacity_is_clamped_and_its_lease_expires():
    cfg = BrokerConfig(heartbeat_s=HB, liveness=3, max_attempts=3, max_capacity=2)
    with Broker(config=cfg) as broker:
        rogue = Rogue(broker.backend_url, capacity=100_000)
        rogue.start()
        rogue.registered.wait(10)
        wait_until(lambda: broker.worker_count() == 1, 10, "the rogue's registration")
        assert broker.workers()[0]["capacity"] == 2 and broker.stats()["capacity_clamped"] == 1
        with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS), \
                BrokerClient(broker.frontend_url, heartbeat_s=HB) as client:
            broker.wait_for_workers(2, 60)
            t0 = time.monotonic()
            results = client.map(noop_jobs(16, timeout_s=2.0), timeout_s=60)
            elapsed = time.monotonic() - t0
        rogue.halt.set()
        rogue.join(10)
        stats = broker.stats()
    print(f"rogue took {len(rogue.jobs)} of 16 jobs; batch done in {elapsed:.1f} s (timeout_s 2.0); "
          f"leases_expired {stats.get('leases_expired')}, timeouts {stats.get('timeouts')}")
    assert [r.P[0, 0, 0] for r in results] == [float(i) for i in range(16)]
    assert 1 <= len(rogue.jobs) <= 2  # clamped: never more than max_capacity, and none after its lease
    assert stats["leases_expired"] == 1
    assert any("lease expired" in reason for reason in rogue.disconnects)


def _monitor_events(sock: zmq.Socket) -> tuple[zmq.Socket, list]:
    """A PAIR receiving ``sock``'s events (a fresh address: libzmq unbinds old ones lazily)."""
    addr = f"inproc://monitor-{uuid.uuid4().hex}"
    sock.monitor(addr, zmq.EVENT_ALL)
    mon = sock.context.socket(zmq.PAIR)
    mon.connect(addr)
    return mon, []


def _wait_event(mon: zmq.Socket, seen: list, wanted: set[int], timeout_s: float, what: str) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if mon.poll(100):
            ev = zmq.utils.monitor.recv_monitor_message(mon)
            seen.append(ev["event"])
            if ev["event"] in wanted:
                return ev["event"]
    raise AssertionError(f"no {what} event within {timeout_s} s (saw {seen})")


def _status_kb(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(f"{field} missing in /proc/{pid}/status")


def test_oversized_frame_disconnects_the_peer_and_memory_does_not_grow(tmp_path):
    """The standalone broker (python -m femdem_protocol.broker) with a 1 MiB message limit: a
    256 MiB frame is cut off by ZMQ_MAXMSGSIZE (2 MiB) before allocation."""
    front, back = free_port(), free_port()
    log = open(tmp_path / "broker.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "femdem_protocol.broker", "--frontend", f"tcp://127.0.0.1:{front}",
                             "--backend", f"tcp://127.0.0.1:{back}", "--insecure",
                             "--max-message-bytes", str(1 << 20)], stdout=log, stderr=subprocess.STDOUT)
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        mon, seen = _monitor_events(sock)
        sock.connect(f"tcp://127.0.0.1:{back}")
        probe(sock, 60)  # the broker runs
        hwm_before = _status_kb(proc.pid, "VmHWM")
        big = b"\0" * (256 << 20)
        sock.send(big, copy=False)
        _wait_event(mon, seen, {zmq.EVENT_DISCONNECTED}, 60, "disconnect after the oversized frame")
        del big
        # a message of small frames over the 1 MiB limit: received frame by frame, refused with an Error
        other = ctx.socket(zmq.DEALER)
        other.setsockopt(zmq.LINGER, 0)
        other.connect(f"tcp://127.0.0.1:{back}")
        other.send_multipart([msgpack.packb({"op": "heartbeat", "v": [2, 0], "id": "big"})] + [b"x" * 500_000] * 4)
        reply = wait_until(lambda: [m for m, _ in decode_many(other.recv_multipart())] if other.poll(100) else None,
                           30, "the oversized Error")
        assert isinstance(reply[0], Error) and reply[0].code == "oversized"
        assert probe(other).code == "unknown_op"  # and it keeps serving
        hwm_after = _status_kb(proc.pid, "VmHWM")
        other.close(0)
        mon.close(0)
        print(f"broker peak RSS {hwm_before / 1024:.0f} MiB -> {hwm_after / 1024:.0f} MiB after a 256 MiB frame")
        assert hwm_after - hwm_before < 32 * 1024, (hwm_before, hwm_after)
        assert proc.poll() is None
    finally:
        sock.close(0)
        proc.terminate()
        proc.wait(15)


def test_curve_wrong_key_or_no_curve_gets_no_job_right_key_does(tmp_path):
    keys = curve.ephemeral()
    with Broker(config=BrokerConfig(heartbeat_s=HB), curve=keys) as broker:
        # a worker process holding the right server key but a client key the broker does not know
        stranger = curve.ephemeral()
        wrong = curve.CurveKeys(keys.server_public, public=stranger.public, secret=stranger.secret)
        with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS, curve=wrong):
            wait_until(lambda: broker.stats().get("curve_denied", 0) >= 1, 60, "a refused handshake")
            assert broker.worker_count() == 0
            # a plain (NULL mechanism) DEALER: its handshake fails, its Ready never reaches the loop
            plain = zmq.Context.instance().socket(zmq.DEALER)
            plain.setsockopt(zmq.LINGER, 0)
            mon, seen = _monitor_events(plain)
            plain.connect(broker.backend_url)
            plain.send_multipart(encode(Ready(worker="plain", capacity=4)))
            _wait_event(mon, seen, {zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL, zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL,
                                    zmq.EVENT_DISCONNECTED}, 30, "a failed handshake")
            assert broker.worker_count() == 0 and broker.stats().get("workers_registered", 0) == 0
            mon.close(0)
            plain.close(0)
            # the right key: it registers and serves; the stranger is still refused meanwhile
            # (the TCP frontend is a CURVE server too: the client needs the keys as well)
            with LocalPool(1, broker.backend_url, None, worker_args=WORKER_ARGS, curve=keys), \
                    BrokerClient(broker.frontend_url, heartbeat_s=HB, curve=keys) as client:
                broker.wait_for_workers(1, 60)
                results = client.map(noop_jobs(8), timeout_s=60)
                assert [r.P[0, 0, 0] for r in results] == [float(i) for i in range(8)]
                assert broker.worker_count() == 1 and broker.stats()["workers_registered"] == 1


def test_keys_from_femdem_keys_files(tmp_path):
    """``femdem keys`` writes the certificates; the broker loads its half, a worker process started with
    ``--keys DIR`` its own, and a batch completes over CURVE; without keys the worker refuses to start."""
    exe = [sys.executable, "-c", "from femdem_protocol.cli import main; main()"]
    d = tmp_path / "keys"
    r = subprocess.run([*exe, "keys", "--out", str(d)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in d.iterdir()) == ["client.key", "client.key_secret", "server.key", "server.key_secret"]
    assert (d / "server.key_secret").stat().st_mode & 0o077 == 0
    again = subprocess.run([*exe, "keys", "--out", str(d)], capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "exist" in again.stdout  # existing keys are kept
    server = curve.load(d, role="server")
    with Broker(config=BrokerConfig(heartbeat_s=HB), curve=server) as broker:
        env = {k: v for k, v in os.environ.items() if not k.startswith("FEMDEM_CURVE_") and k != curve.ENV_DIR}
        no_keys = subprocess.run([sys.executable, "-m", "femdem_rve.worker", "--broker", broker.backend_url,
                                  "--no-warmup", "--health-file", ""], env=env, capture_output=True, text=True,
                                 timeout=120)
        assert no_keys.returncode == 2 and "--insecure" in no_keys.stderr and "Traceback" not in no_keys.stderr
        proc = subprocess.Popen([sys.executable, "-m", "femdem_rve.worker", "--broker", broker.backend_url,
                                 "--keys", str(d), *WORKER_ARGS, "--health-file", ""], env=env)
        try:
            broker.wait_for_workers(1, 60)
            with BrokerClient(broker.frontend_url, heartbeat_s=HB, curve=curve.load(d, role="client")) as client:
                assert [r.P[0, 0, 0] for r in client.map(noop_jobs(4))] == [0.0, 1.0, 2.0, 3.0]
        finally:
            proc.terminate()
            proc.wait(20)


def test_client_with_an_unknown_key_gets_broker_unavailable_not_a_hang():
    """A refused handshake leaves the client's DEALER without a pipe: its sends must not block."""
    from femdem_macro.service.client import BrokerUnavailable

    keys, stranger = curve.ephemeral(), curve.ephemeral()
    wrong = curve.CurveKeys(keys.server_public, public=stranger.public, secret=stranger.secret)
    with Broker(config=BrokerConfig(heartbeat_s=HB), curve=keys) as broker, \
            BrokerClient(broker.frontend_url, heartbeat_s=HB, broker_timeout_s=2.0, curve=wrong) as client:
        with pytest.raises(BrokerUnavailable):
            client.map(noop_jobs(3))
        assert not client.ping(0.5)
        assert broker.stats()["curve_denied"] >= 1 and broker.stats().get("submitted", 0) == 0


def test_femdem_worker_without_keys_exits_2_naming_the_options(tmp_path):
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("FEMDEM_CURVE_") and k not in (curve.ENV_DIR, curve.ENV_INSECURE)}
    r = subprocess.run([sys.executable, "-m", "femdem_protocol", "worker", "--broker", "tcp://127.0.0.1:1",
                        "--store", f"local:{tmp_path / 'store'}", "--health-file", ""],
                       capture_output=True, text=True, timeout=180, env=env)
    assert r.returncode == 2, r.stderr
    assert "--keys" in r.stderr and "--insecure" in r.stderr and "Traceback" not in r.stderr
    bad = subprocess.run([sys.executable, "-m", "femdem_protocol", "worker", "--broker", "tcp://127.0.0.1:1",
                          "--store", f"local:{tmp_path / 'store'}", "--health-file", "", "--keys",
                          str(tmp_path / "nowhere")], capture_output=True, text=True, timeout=180, env=env)
    assert bad.returncode == 2 and "no such key directory" in bad.stderr and "Traceback" not in bad.stderr
