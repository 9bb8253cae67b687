"""The RVE job broker: a thin ZeroMQ loop around :mod:`femdem_macro.service.broker_state`.

Two ROUTER sockets (``ROUTER_MANDATORY`` on both, every send checked): the *frontend* for driver
clients (DEALER), the *backend* for workers (DEALER). Run it embedded in the driver process
(:meth:`Broker.start` runs the loop in a daemon thread) or standalone
(``python -m femdem_macro.service --frontend tcp://*:5555 --backend tcp://*:5556``).

Messages to one peer produced in one loop turn are sent as one batched multipart message
(:func:`~femdem_protocol.wire.encode_many`). Every incoming message is checked at the edge
(:func:`~femdem_protocol.wire.split_many`: its envelope, version, op, frame count, array lengths
and size); a malformed, truncated, oversized or wrong-version message gets an explicit
:class:`~femdem_protocol.messages.Error` reply and the loop keeps serving. Like a Majordomo broker,
of a job or a result it decodes only the fields it routes on (``run``, ``timeout_s``,
``attempt``, ...; each type-checked); the receiver decodes the rest: a worker answers a job with a
malformed field with an ``Error`` naming it, which fails that job (it would fail anywhere), and a
client turns a malformed result into a failure of its job.
"""
from __future__ import annotations

import argparse
import errno
import logging
import threading
import time
from typing import Any

import msgpack
import zmq

from femdem_protocol.messages import Cancel, Disconnect, Error, Heartbeat, Ready
from femdem_protocol.wire import MAX_MESSAGE_BYTES, ProtocolError, build, encode, field, split_many

from .broker_state import (BrokerConfig, BrokerState, ClientCancel, ClientSeen, ClientSubmit,
                           PeerUnreachable,
                           SendJob, SendToClient, SendToWorker, Tick, WorkerDisconnect, WorkerReady,
                           WorkerRejected, WorkerResult, WorkerSeen, handle)

__all__ = ["Broker", "main"]

log = logging.getLogger(__name__)

_BATCH = 256  # messages drained from one socket per loop turn
_MORE = int(zmq.SNDMORE | zmq.NOBLOCK)
_LAST = int(zmq.NOBLOCK)


def _with_attempt(frames: list[Any], attempt: int) -> list[Any]:
    """Frames of a job with the header field ``attempt`` replaced (only done on re-dispatch)."""
    header = msgpack.unpackb(frames[0], raw=False)
    header["f"]["attempt"] = attempt
    return [msgpack.packb(header, use_bin_type=True), *frames[1:]]


class Broker:
    """ZeroMQ broker between driver clients and DEM workers.

    Parameters
    ----------
    frontend, backend : endpoints to bind (``tcp://127.0.0.1:*`` picks a free port; ``ipc://...``).
    config : heartbeat interval, liveness and max attempts (:class:`BrokerConfig`).
    max_message_bytes : larger messages are rejected with ``Error(code="oversized")``.
    """

    def __init__(self, frontend: str = "tcp://127.0.0.1:*", backend: str = "tcp://127.0.0.1:*",
                 config: BrokerConfig | None = None, *, max_message_bytes: int = MAX_MESSAGE_BYTES,
                 context: zmq.Context | None = None) -> None:
        self.config = config or BrokerConfig()
        self.state = BrokerState(config=self.config)
        self.max_message_bytes = max_message_bytes
        self._ctx = context or zmq.Context.instance()
        self.frontend = self._bind(frontend)
        try:
            self.backend = self._bind(backend)
        except zmq.ZMQError:
            self.frontend.close(0)
            raise
        self.frontend_url = self.frontend.getsockopt_string(zmq.LAST_ENDPOINT)
        self.backend_url = self.backend.getsockopt_string(zmq.LAST_ENDPOINT)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._deferred: list[tuple[bytes, list[Any]]] = []  # client replies that hit a full queue
        self._outbox: dict[tuple[zmq.Socket, bytes], tuple[list, list, list]] = {}
        self._lock = threading.Lock()  # guards reads of state from other threads

    def _bind(self, endpoint: str) -> zmq.Socket:
        sock = self._ctx.socket(zmq.ROUTER)
        sock.setsockopt(zmq.ROUTER_MANDATORY, 1)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.SNDHWM, 100_000)
        sock.setsockopt(zmq.RCVHWM, 100_000)
        sock.bind(endpoint)
        return sock

    # --- public API ------------------------------------------------------------------------------

    def start(self) -> "Broker":
        """Run the loop in a daemon thread (embedded mode)."""
        self._thread = threading.Thread(target=self.run, name="femdem-broker", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the loop and close the sockets."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def __enter__(self) -> "Broker":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def worker_count(self) -> int:
        """Number of live registered workers."""
        with self._lock:
            return len(self.state.workers)

    def workers(self) -> list[dict]:
        """The registered workers: name, capacity, threads, jobs in flight, draining."""
        with self._lock:
            return [{"name": w.name, "capacity": w.capacity, "threads": w.threads,
                     "in_flight": len(w.inflight), "draining": w.draining}
                    for w in self.state.workers.values()]

    def queue_depth(self) -> int:
        """Jobs waiting for a worker."""
        with self._lock:
            return sum(1 for j in self.state.jobs.values() if j.worker is None)

    def stats(self) -> dict[str, int]:
        """A copy of the broker counters (dispatched, redispatched, duplicates_dropped, ...)."""
        with self._lock:
            return dict(self.state.stats)

    def latency(self) -> dict:
        """Submit-to-result time of finished jobs: ``{"count", "sum" [s], "buckets": {le [s]: n}}``."""
        with self._lock:
            lat = self.state.latency
            return {"count": lat["count"], "sum": lat["sum"], "buckets": dict(lat["buckets"])}

    def wait_for_workers(self, n: int, timeout_s: float = 30.0) -> None:
        """Block until ``n`` workers are registered; raise TimeoutError otherwise."""
        deadline = time.monotonic() + timeout_s
        while self.worker_count() < n:
            if time.monotonic() > deadline:
                raise TimeoutError(f"only {self.worker_count()} of {n} workers registered at "
                                   f"{self.backend_url} within {timeout_s} s")
            time.sleep(0.02)

    # --- loop ------------------------------------------------------------------------------------

    def run(self) -> None:
        """Serve until :meth:`stop`."""
        poller = zmq.Poller()
        poller.register(self.frontend, zmq.POLLIN)
        poller.register(self.backend, zmq.POLLIN)
        tick_every = self.config.heartbeat_s / 4
        next_tick = time.monotonic() + tick_every
        try:
            while not self._stop.is_set():
                timeout_ms = max(0.0, (next_tick - time.monotonic()) * 1000)
                ready = dict(poller.poll(timeout_ms if not self._deferred else min(timeout_ms, 5)))
                if self.backend in ready:
                    self._drain(self.backend, self._on_worker_message)
                if self.frontend in ready:
                    self._drain(self.frontend, self._on_client_message, flush_each=True)
                if self._deferred:
                    self._flush_deferred()
                now = time.monotonic()
                if now >= next_tick:
                    self._apply(Tick(now))
                    self._flush()
                    next_tick = now + tick_every
        finally:
            self.frontend.close(0)
            self.backend.close(0)

    def _drain(self, sock: zmq.Socket, on_message, flush_each: bool = False) -> None:
        """Handle up to ``_BATCH`` waiting messages of ``sock``, then send what they produced.

        ``flush_each``: send after every message (the frontend: a client's batch of jobs is
        dispatched before the next batch is decoded, so the first job of a ``map`` starts at once).
        """
        for _ in range(_BATCH):
            try:
                msg = sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            if len(msg) < 2:
                continue
            peer = msg[0]
            for header, frames in split_many(msg[1:], self.max_message_bytes):
                if type(header) is dict:
                    try:
                        on_message(peer, header, frames)
                    except ProtocolError as exc:
                        self._reply_error(sock, peer, exc)
                else:
                    self._reply_error(sock, peer, header)
            if flush_each:
                self._flush()
        self._flush()

    def _apply(self, event) -> None:
        with self._lock:
            _, actions = handle(self.state, event)
        for action in actions:
            self._execute(action)

    # --- incoming --------------------------------------------------------------------------------

    def _reply_error(self, sock: zmq.Socket, peer: bytes, exc: ProtocolError) -> None:
        log.warning("rejected message from %r: %s", peer, exc)
        with self._lock:
            self.state.stats["rejected_messages"] += 1
        self._queue(sock, peer, encode(Error(id=exc.request_id, code=exc.code, message=str(exc))))

    def _on_client_message(self, client: bytes, header: dict, frames: list[Any]) -> None:
        """``header`` passed :func:`split_many`; a job is forwarded with only its routing fields
        decoded (a :class:`ProtocolError` raised here is answered with an Error by the caller)."""
        now = time.monotonic()
        op = header["op"]
        if op == "job":
            if not header["id"]:
                raise ProtocolError("job: empty 'id'")
            self._apply(ClientSubmit(now, client, header["id"], frames, run=field(header, "run"),
                                     timeout_s=field(header, "timeout_s")))
            return
        msg = build(header, frames)
        if isinstance(msg, Cancel):
            self._apply(ClientCancel(now, client, run=msg.run, jobs=tuple(msg.jobs)))
        elif isinstance(msg, Heartbeat):
            self._apply(ClientSeen(now, client))
            self._queue(self.frontend, client, encode(Heartbeat(id=msg.id)))
        else:
            raise ProtocolError(f"op {msg.op!r} is not accepted from a client", code="unexpected",
                                request_id=msg.id)

    def _on_worker_message(self, wid: bytes, header: dict, frames: list[Any]) -> None:
        """As :meth:`_on_client_message`, for a worker: results and failures are forwarded with
        only ``attempt`` (and a failure's ``retryable`` and ``error``) decoded."""
        now = time.monotonic()
        op = header["op"]
        if op == "result":
            self._apply(WorkerResult(now, wid, header["id"], field(header, "attempt"), frames))
            return
        if op == "failure":
            self._apply(WorkerResult(now, wid, header["id"], field(header, "attempt"), frames, ok=False,
                                     retryable=field(header, "retryable"), error=field(header, "error")))
            return
        msg = build(header, frames)
        if isinstance(msg, Ready):
            self._apply(WorkerReady(now, wid, msg.worker, msg.capacity, msg.threads))
        elif isinstance(msg, Disconnect):
            self._apply(WorkerDisconnect(now, wid, tuple(msg.handback), msg.final))
        elif isinstance(msg, Error):
            log.warning("worker %r reports error %s: %s", wid, msg.code, msg.message)
            self._apply(WorkerRejected(now, wid, msg.id, msg.code, msg.message))
        elif isinstance(msg, Heartbeat):
            self._apply(WorkerSeen(now, wid))
        else:
            raise ProtocolError(f"op {msg.op!r} is not accepted from a worker", code="unexpected",
                                request_id=msg.id)

    # --- outgoing: batched per peer, flushed once per loop turn -----------------------------------

    def _queue(self, sock: zmq.Socket, peer: bytes, frames: list[Any], job_id: str | None = None,
               critical: bool = True) -> None:
        """Queue ``frames`` for ``peer``; ``job_id`` marks a dispatch (re-queued if the send fails),
        ``critical=False`` a message whose loss needs no reaction (a Disconnect)."""
        entry = self._outbox.setdefault((sock, peer), ([], [], [False]))
        entry[0].extend(frames)
        if job_id is not None:
            entry[1].append(job_id)
        entry[2][0] |= critical

    def _flush(self) -> None:
        """Send every queued batch (one multipart message per peer), checking each send."""
        while self._outbox:
            outbox, self._outbox = self._outbox, {}
            for (sock, peer), (frames, job_ids, critical) in outbox.items():
                outcome = self._send(sock, peer, frames)
                if outcome == "ok":
                    continue
                now = time.monotonic()
                if sock is self.frontend:
                    if outcome == "full":
                        self._deferred.append((peer, frames))  # a slow client: retry, never drop
                    else:
                        self._apply(PeerUnreachable(now, peer, False))
                elif job_ids:
                    for job_id in job_ids:
                        self._apply(PeerUnreachable(now, peer, True, job_id, gone=outcome == "gone"))
                elif outcome == "gone" and critical[0]:
                    self._apply(PeerUnreachable(now, peer, True))

    def _send(self, sock: zmq.Socket, peer: bytes, frames: list[Any]) -> str:
        """Send with ROUTER_MANDATORY semantics: ``"ok"``, ``"full"`` (zmq.Again) or ``"gone"``."""
        try:
            sock.send(peer, _MORE)  # int flags: pyzmq's enum arithmetic per frame is costly
            for frame in frames[:-1]:
                sock.send(frame, _MORE)
            sock.send(frames[-1], _LAST)
            return "ok"
        except zmq.Again:
            return "full"
        except zmq.ZMQError as exc:
            if exc.errno == errno.EHOSTUNREACH:
                return "gone"
            raise

    def _execute(self, action) -> None:
        if isinstance(action, SendJob):
            frames = action.frames if action.attempt == 0 else _with_attempt(action.frames, action.attempt)
            self._queue(self.backend, action.wid, frames, job_id=action.job_id)
        elif isinstance(action, SendToWorker):
            self._queue(self.backend, action.wid, encode(action.message),
                        critical=not isinstance(action.message, Disconnect))
        elif isinstance(action, SendToClient):
            frames = action.frames if action.frames is not None else encode(action.message)
            self._queue(self.frontend, action.client, frames)

    def _flush_deferred(self) -> None:
        pending, self._deferred = self._deferred, []
        for client, frames in pending:
            self._queue(self.frontend, client, frames)
        self._flush()


def main(argv: list[str] | None = None) -> None:
    """Standalone broker: ``python -m femdem_macro.service --frontend ... --backend ...``."""
    p = argparse.ArgumentParser(description="femdem RVE job broker")
    p.add_argument("--frontend", default="tcp://*:5555", help="endpoint for driver clients")
    p.add_argument("--backend", default="tcp://*:5556", help="endpoint for workers")
    p.add_argument("--heartbeat-s", type=float, default=1.0)
    p.add_argument("--liveness", type=int, default=3)
    p.add_argument("--max-attempts", type=int, default=3)
    p.add_argument("--client-timeout-s", type=float, default=30.0)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    broker = Broker(a.frontend, a.backend, BrokerConfig(a.heartbeat_s, a.liveness, a.max_attempts, a.client_timeout_s))
    log.info("broker: clients at %s, workers at %s", broker.frontend_url, broker.backend_url)
    try:
        broker.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
