"""The RVE job broker: a thin ZeroMQ loop around :mod:`femdem_protocol.broker.state`.

Two ROUTER sockets (``ROUTER_MANDATORY`` on both, every send checked): the *frontend* for driver
clients (DEALER), the *backend* for workers (DEALER). Run it embedded in the driver process
(:meth:`Broker.start` runs the loop in a daemon thread) or standalone
(``femdem broker`` or ``python -m femdem_protocol.broker --frontend tcp://*:5555 --backend tcp://*:5556``).

Messages to one peer produced in one loop turn are sent as one batched multipart message
(:func:`~femdem_protocol.wire.encode_many`). Every incoming message is checked at the edge
(:func:`~femdem_protocol.wire.split_many`: its envelope, version, op, frame count, array lengths
and size); a malformed, truncated, oversized or wrong-version message gets an explicit
:class:`~femdem_protocol.messages.Error` reply and the loop keeps serving. Like a Majordomo broker,
of a job or a result it decodes only the fields it routes on (``run``, ``timeout_s``,
``attempt``, ...; each type-checked); the receiver decodes the rest: a worker answers a job with a
malformed field with an ``Error`` naming it, which fails that job (it would fail anywhere), and a
client turns a malformed result into a failure of its job.

Hostile input (issue 20): every decode path is total (:mod:`femdem_protocol.wire` raises only
``ProtocolError``); each rejection is counted (``rejected_messages``, ``rejected_<code>``), logged
at most once a minute per peer (:class:`~femdem_protocol.peer_log.PeerLog`) and answered with an
``Error``. A frame larger than ``max_frame_bytes`` is refused by libzmq itself (``ZMQ_MAXMSGSIZE``,
set before bind: the peer is disconnected before the frame is allocated); a multipart message whose
frames add up to more than ``max_message_bytes`` is received frame by frame and dropped as it
arrives (``oversized_dropped``), so memory never holds more than one frame of it. An exception of
any other type while handling one message is a bug: it is logged with its traceback, counted
(``handler_errors``) and the message dropped; the loop goes on. If the loop itself dies (an error
outside the handling of one message), :meth:`Broker.run` restarts it on the same sockets and state
(``loop_restarts``; the queued jobs and registered workers live in :attr:`Broker.state`, not in the
thread, so nothing is lost and workers need not reconnect), at most ``max_restarts`` times in
``restart_window_s``; beyond that the broker is dead: :attr:`Broker.alive` is False,
:meth:`Broker.workers` raises :class:`BrokerStopped` (the API's ``/readyz`` answers 503) and the
error is logged as CRITICAL (standalone: the process exits with it).

Authentication: with ``curve`` (:class:`~femdem_protocol.curve.CurveKeys`) the TCP/IPC sockets are
CURVE servers and a ZAP handler admits only the allowed client keys (``curve_denied`` counts the
refused handshakes); ``inproc://`` endpoints (same process) need none.
"""

from __future__ import annotations

import argparse
import errno
import logging
import os
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from typing import Any, cast

import msgpack
import zmq

from femdem_protocol import curve as zcurve
from femdem_protocol.messages import Cancel, Disconnect, Error, Heartbeat, Message, Ready
from femdem_protocol.peer_log import PeerLog
from femdem_protocol.wire import MAX_HEADER_BYTES, MAX_MESSAGE_BYTES, ProtocolError, build, encode, field, split_many

from .state import (
    BrokerConfig,
    BrokerState,
    ClientCancel,
    ClientSeen,
    ClientSubmit,
    PeerUnreachable,
    SendJob,
    SendToClient,
    SendToWorker,
    Tick,
    WorkerDisconnect,
    WorkerReady,
    WorkerRejected,
    WorkerResult,
    WorkerSeen,
    handle,
)

__all__ = ["Broker", "BrokerStopped", "limits_from_env", "main"]

log = logging.getLogger(__name__)

_BATCH = 256  # messages drained from one socket per loop turn
_MORE = int(zmq.SNDMORE | zmq.NOBLOCK)
_LAST = int(zmq.NOBLOCK)


def _with_attempt(frames: list[Any], attempt: int) -> list[Any]:
    """Frames of a job with the header field ``attempt`` replaced (only done on re-dispatch; the
    header passed the envelope check, so ``f`` is a map or absent)."""
    header = msgpack.unpackb(frames[0], raw=False)
    header.setdefault("f", {})["attempt"] = attempt
    return [msgpack.packb(header, use_bin_type=True), *frames[1:]]


class BrokerStopped(RuntimeError):
    """The broker's loop is not running (it died more often than its restart budget allows)."""


def _env_int(name: str, default: int, lo: int = 1) -> int:
    raw = os.environ.get(name, "").strip()
    if not raw:
        return default
    try:
        value = int(raw)
    except ValueError:
        raise zcurve.PortSettingError(f"{name}={raw!r:.40} is not an integer") from None
    if value < lo:
        raise zcurve.PortSettingError(f"{name}={value} must be >= {lo}")
    return value


def limits_from_env() -> dict[str, int]:
    """The broker port's limits from the environment (what a deployment sets):
    ``FEMDEM_BROKER_MAX_MESSAGE_BYTES`` (default 64 MiB), ``FEMDEM_BROKER_MAX_FRAME_BYTES`` (the
    socket's ZMQ_MAXMSGSIZE, default the message limit + 1 MiB) and ``FEMDEM_BROKER_MAX_CAPACITY``
    (most jobs on one worker, default 64). Raises
    :class:`~femdem_protocol.curve.PortSettingError` naming a bad variable."""
    message = _env_int("FEMDEM_BROKER_MAX_MESSAGE_BYTES", MAX_MESSAGE_BYTES)
    return {
        "max_message_bytes": message,
        "max_frame_bytes": _env_int("FEMDEM_BROKER_MAX_FRAME_BYTES", message + MAX_HEADER_BYTES),
        "max_capacity": _env_int("FEMDEM_BROKER_MAX_CAPACITY", BrokerConfig.max_capacity),
    }


class Broker:
    """ZeroMQ broker between driver clients and DEM workers.

    Parameters
    ----------
    frontend, backend : endpoints to bind (``tcp://127.0.0.1:*`` picks a free port; ``ipc://...``).
    config : heartbeat interval, liveness, max attempts, max capacity (:class:`BrokerConfig`).
    max_message_bytes : larger messages (all frames) are rejected with ``Error(code="oversized")``.
    max_frame_bytes : ``ZMQ_MAXMSGSIZE`` of both sockets: a peer that sends a larger frame is
        disconnected by libzmq before the frame is allocated. Default ``max_message_bytes`` + 1 MiB
        (no legit frame is larger than a whole message; the margin lets a message just over the
        limit get an explicit Error reply rather than a silent disconnect).
    curve : CURVE keys (server half) for the TCP/IPC endpoints; None: no authentication (the
        library default: the entry points, the macro driver's ``EmbeddedService``,
        ``femdem serve`` and :func:`main`, turn it on unless asked not to).
    max_restarts, restart_window_s : restart budget of the loop (see the module docstring).
    """

    def __init__(
        self,
        frontend: str = "tcp://127.0.0.1:*",
        backend: str = "tcp://127.0.0.1:*",
        config: BrokerConfig | None = None,
        *,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        max_frame_bytes: int | None = None,
        curve: zcurve.CurveKeys | None = None,
        context: zmq.Context | None = None,
        max_restarts: int = 5,
        restart_window_s: float = 60.0,
    ) -> None:
        self.config = config or BrokerConfig()
        self.state = BrokerState(config=self.config)
        # exported from the start (femdem_broker_* in /metrics), so that an alert can watch them
        self.state.stats.update(
            dict.fromkeys(
                (
                    "rejected_messages",
                    "handler_errors",
                    "loop_restarts",
                    "oversized_dropped",
                    "capacity_clamped",
                    "leases_expired",
                ),
                0,
            )
        )
        self.max_message_bytes = max_message_bytes
        self.max_frame_bytes = max_frame_bytes or max_message_bytes + MAX_HEADER_BYTES
        self.curve = curve
        self.max_restarts = max_restarts
        self.restart_window_s = restart_window_s
        self._domain = f"femdem-broker-{uuid.uuid4().hex[:12]}"
        self._ctx = context or zmq.Context.instance()
        self._peer_log = PeerLog(log)
        self.failure: BaseException | None = None
        self._running = threading.Event()
        self.frontend = self._bind(frontend)
        try:
            self.backend = self._bind(backend)
        except zmq.ZMQError:
            self.frontend.close(0)
            self._release_curve()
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
        sock.setsockopt(zmq.MAXMSGSIZE, self.max_frame_bytes)  # before bind: applies to every peer
        try:
            if self.curve is not None and not endpoint.startswith("inproc://"):
                zcurve.secure_server(sock, self.curve, self._domain)
            sock.bind(endpoint)
        except BaseException:
            sock.close(0)
            raise
        return sock

    def _release_curve(self) -> None:
        if self.curve is not None:
            zcurve.release_server(self._ctx, self._domain)

    @property
    def alive(self) -> bool:
        """True while the loop runs (False before :meth:`start`, after :meth:`stop` and once the
        loop died beyond its restart budget)."""
        return self._running.is_set() and self.failure is None

    def _check_alive(self) -> None:
        if self.failure is not None:
            raise BrokerStopped(f"the broker loop died: {type(self.failure).__name__}: {self.failure}")

    # --- public API ------------------------------------------------------------------------------

    def start(self) -> Broker:
        """Run the loop in a daemon thread (embedded mode)."""
        self._running.set()  # alive from now on (not only once the thread got to run)
        self._thread = threading.Thread(target=self.run, name="femdem-broker", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the loop and close the sockets."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        elif not self._running.is_set() and not self.frontend.closed:  # the loop never ran
            self.frontend.close(0)
            self.backend.close(0)
            self._release_curve()

    def __enter__(self) -> Broker:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def worker_count(self) -> int:
        """Number of live registered workers (raises :class:`BrokerStopped` if the loop is dead)."""
        self._check_alive()
        with self._lock:
            return len(self.state.workers)

    def workers(self) -> list[dict]:
        """The registered workers: name, capacity, threads, jobs in flight, draining, ``state``
        (``draining``, ``busy`` with jobs in flight, else ``idle``) and ``jobs``, the jobs in flight
        oldest first as ``{"id", "run"}`` (raises :class:`BrokerStopped` if the loop is dead: a dead
        broker serves nobody)."""
        self._check_alive()
        with self._lock:
            jobs = self.state.jobs
            return [
                {
                    "name": w.name,
                    "capacity": w.capacity,
                    "threads": w.threads,
                    "in_flight": len(w.inflight),
                    "draining": w.draining,
                    "state": "draining" if w.draining else ("busy" if w.inflight else "idle"),
                    "jobs": [{"id": j, "run": jobs[j].run if j in jobs else ""} for j in w.inflight],
                }
                for w in self.state.workers.values()
            ]

    def queue_depth(self) -> int:
        """Jobs waiting for a worker."""
        with self._lock:
            return sum(1 for j in self.state.jobs.values() if j.worker is None)

    def stats(self) -> dict[str, int]:
        """A copy of the broker counters (dispatched, redispatched, duplicates_dropped,
        rejected_messages, handler_errors, loop_restarts, curve_denied, ...)."""
        with self._lock:
            stats = dict(self.state.stats)
        if self.curve is not None:
            stats["curve_denied"] = zcurve.denied_handshakes(self._ctx, self._domain)
        return stats

    def latency(self) -> dict:
        """Submit-to-result time of finished jobs: ``{"count", "sum" [s], "buckets": {le [s]: n}}``."""
        with self._lock:
            lat = self.state.latency
            return {"count": lat["count"], "sum": lat["sum"], "buckets": dict(lat["buckets"])}

    def wait_for_workers(self, n: int, timeout_s: float = 30.0) -> None:
        """Block until ``n`` workers are registered; raise TimeoutError otherwise."""
        deadline = time.monotonic() + timeout_s
        while self.worker_count() < n:  # raises BrokerStopped if the loop died
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"only {self.worker_count()} of {n} workers registered at {self.backend_url} within {timeout_s} s"
                )
            time.sleep(0.02)

    # --- loop ------------------------------------------------------------------------------------

    def run(self) -> None:
        """Serve until :meth:`stop`; restart the loop after an unexpected error (within the budget),
        then close the sockets. Raises the error that exhausted the budget."""
        restarts: deque[float] = deque()
        self._running.set()
        try:
            while True:
                try:
                    self._loop()
                    return
                except zmq.ContextTerminated:
                    return
                except Exception as exc:
                    if self._stop.is_set():
                        return
                    now = time.monotonic()
                    restarts.append(now)
                    while now - restarts[0] > self.restart_window_s:
                        restarts.popleft()
                    with self._lock:
                        self.state.stats["loop_restarts"] += 1
                    if len(restarts) > self.max_restarts:
                        self.failure = exc
                        log.critical(
                            "broker loop died %d times in %.0f s: giving up (the broker is not ready any more)",
                            len(restarts),
                            self.restart_window_s,
                            exc_info=True,
                        )
                        raise
                    log.error("broker loop died: restarting it on the same sockets and state", exc_info=True)
                    self._stop.wait(0.05)
        finally:
            self._running.clear()
            self.frontend.close(0)
            self.backend.close(0)
            self._release_curve()

    def _loop(self) -> None:
        """One life of the serving loop (see :meth:`run`)."""
        poller = zmq.Poller()
        poller.register(self.frontend, zmq.POLLIN)
        poller.register(self.backend, zmq.POLLIN)
        tick_every = self.config.heartbeat_s / 4
        next_tick = time.monotonic() + tick_every
        try:
            while not self._stop.is_set():
                timeout_ms = max(0.0, (next_tick - time.monotonic()) * 1000)
                # int: what Poller.poll makes of a float (it is typed for ints)
                ready = dict(poller.poll(int(timeout_ms if not self._deferred else min(timeout_ms, 5))))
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
            poller.unregister(self.frontend)
            poller.unregister(self.backend)

    def _drain(
        self, sock: zmq.Socket, on_message: Callable[[bytes, dict[str, Any], list[Any]], None], flush_each: bool = False
    ) -> None:
        """Handle up to ``_BATCH`` waiting messages of ``sock``, then send what they produced.

        ``flush_each``: send after every message (the frontend: a client's batch of jobs is
        dispatched before the next batch is decoded, so the first job of a ``map`` starts at once).
        """
        for _ in range(_BATCH):
            try:
                msg = self._recv(sock)
            except zmq.Again:
                break
            peer = msg[0]
            if len(msg) < 2:
                if len(msg) == 1 and msg[0] is not None:  # an identity alone: an empty message
                    self._reply_error(sock, peer, ProtocolError("empty message: no header frame"))
                continue
            if msg[1] is None:  # frames over max_message_bytes, dropped as they arrived
                self._reply_error(
                    sock,
                    peer,
                    ProtocolError(f"message exceeds the limit of {self.max_message_bytes} bytes", code="oversized"),
                )
                continue
            try:
                parts = split_many(msg[1:], self.max_message_bytes)
            except Exception:  # split_many is total: a bug of the decoder, not a reason to stop
                with self._lock:
                    self.state.stats["handler_errors"] += 1
                log.exception("broker: error splitting a message from %r (dropped)", peer)
                continue
            self._handle_parts(sock, peer, parts, on_message)
            if flush_each:
                self._flush()
        self._flush()

    def _handle_parts(
        self,
        sock: zmq.Socket,
        peer: bytes,
        parts: list[tuple[dict[str, Any] | ProtocolError, list[Any]]],
        on_message: Callable[[bytes, dict[str, Any], list[Any]], None],
    ) -> None:
        """Hand each message of a split multipart message to ``on_message``; answer a message that
        failed to split, or that ``on_message`` refused, with an error."""
        for header, frames in parts:
            if isinstance(header, dict):
                try:
                    on_message(peer, header, frames)
                except ProtocolError as exc:
                    self._reply_error(sock, peer, exc)
                except Exception:  # a bug, not the peer's input: drop this message, keep serving
                    with self._lock:
                        self.state.stats["handler_errors"] += 1
                    log.exception("broker: error handling %r from %r (message dropped)", header.get("op"), peer)
            else:
                self._reply_error(sock, peer, header)

    def _recv(self, sock: zmq.Socket) -> list[Any]:
        """One multipart message (identity first), frame by frame: once the frames after the
        identity add up to more than ``max_message_bytes`` the rest is received and discarded,
        and ``[identity, None]`` is returned (memory holds one frame of it at a time)."""
        frames: list[Any] = [sock.recv(zmq.NOBLOCK)]
        total = 0
        over = False
        while sock.getsockopt(zmq.RCVMORE):
            frame = sock.recv()  # the parts of a message arrive together: no wait here
            if over:
                continue
            total += len(frame)
            if total > self.max_message_bytes:
                over = True
                frames = [frames[0], None]
                with self._lock:
                    self.state.stats["oversized_dropped"] += 1
            else:
                frames.append(frame)
        return frames

    def _apply(self, event) -> None:
        with self._lock:
            _, actions = handle(self.state, event)
        for action in actions:
            self._execute(action)

    # --- incoming --------------------------------------------------------------------------------

    def _reply_error(self, sock: zmq.Socket, peer: bytes, exc: ProtocolError) -> None:
        self._peer_log.warn(peer, "rejected message from %r: %s", peer, exc)
        with self._lock:
            self.state.stats["rejected_messages"] += 1
            self.state.stats[f"rejected_{exc.code}"] += 1
        self._queue(sock, peer, encode(Error(id=exc.request_id, code=exc.code, message=str(exc)[:1000])))

    def _on_client_message(self, client: bytes, header: dict, frames: list[Any]) -> None:
        """``header`` passed :func:`split_many`; a job is forwarded with only its routing fields
        decoded (a :class:`ProtocolError` raised here is answered with an Error by the caller)."""
        now = time.monotonic()
        op = header["op"]
        if op == "job":
            if not header["id"]:
                raise ProtocolError("job: empty 'id'")
            self._apply(
                ClientSubmit(
                    now, client, header["id"], frames, run=field(header, "run"), timeout_s=field(header, "timeout_s")
                )
            )
            return
        msg = build(header, frames)
        if isinstance(msg, Cancel):
            self._apply(ClientCancel(now, client, run=msg.run, jobs=tuple(msg.jobs)))
        elif isinstance(msg, Heartbeat):
            self._apply(ClientSeen(now, client))
            self._queue(self.frontend, client, encode(Heartbeat(id=msg.id)))
        else:
            raise ProtocolError(f"op {msg.op!r} is not accepted from a client", code="unexpected", request_id=msg.id)

    def _on_worker_message(self, wid: bytes, header: dict, frames: list[Any]) -> None:
        """As :meth:`_on_client_message`, for a worker: results and failures are forwarded with
        only ``attempt`` (and a failure's ``retryable`` and ``error``) decoded."""
        now = time.monotonic()
        op = header["op"]
        if op == "result":
            self._apply(WorkerResult(now, wid, header["id"], field(header, "attempt"), frames))
            return
        if op == "failure":
            self._apply(
                WorkerResult(
                    now,
                    wid,
                    header["id"],
                    field(header, "attempt"),
                    frames,
                    ok=False,
                    retryable=field(header, "retryable"),
                    error=field(header, "error"),
                )
            )
            return
        msg = build(header, frames)
        if isinstance(msg, Ready):
            if msg.capacity > self.config.max_capacity:
                self._peer_log.warn(
                    (wid, "capacity"),
                    "worker %r (%r) advertises capacity %d: clamped to max_capacity %d",
                    wid,
                    msg.worker,
                    msg.capacity,
                    self.config.max_capacity,
                )
            self._apply(WorkerReady(now, wid, msg.worker, msg.capacity, msg.threads))
        elif isinstance(msg, Disconnect):
            self._apply(WorkerDisconnect(now, wid, tuple(msg.handback), msg.final))
        elif isinstance(msg, Error):
            log.warning("worker %r reports error %s: %s", wid, msg.code, msg.message)
            self._apply(WorkerRejected(now, wid, msg.id, msg.code, msg.message))
        elif isinstance(msg, Heartbeat):
            self._apply(WorkerSeen(now, wid))
        else:
            raise ProtocolError(f"op {msg.op!r} is not accepted from a worker", code="unexpected", request_id=msg.id)

    # --- outgoing: batched per peer, flushed once per loop turn -----------------------------------

    def _queue(
        self, sock: zmq.Socket, peer: bytes, frames: list[Any], job_id: str | None = None, critical: bool = True
    ) -> None:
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
            self._queue(
                self.backend, action.wid, encode(action.message), critical=not isinstance(action.message, Disconnect)
            )
        elif isinstance(action, SendToClient):
            # a SendToClient without frames holds a message
            frames = action.frames if action.frames is not None else encode(cast(Message, action.message))
            self._queue(self.frontend, action.client, frames)

    def _flush_deferred(self) -> None:
        pending, self._deferred = self._deferred, []
        for client, frames in pending:
            self._queue(self.frontend, client, frames)
        self._flush()


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Standalone broker: ``python -m femdem_protocol.broker --frontend ... --backend ...``
    (``femdem broker ...``; ``prog`` names the command in its usage and errors)."""
    p = argparse.ArgumentParser(prog=prog, description="femdem RVE job broker")
    p.add_argument("--frontend", default="tcp://*:5555", help="endpoint for driver clients")
    p.add_argument("--backend", default="tcp://*:5556", help="endpoint for workers")
    p.add_argument("--heartbeat-s", type=float, default=1.0)
    p.add_argument("--liveness", type=int, default=3)
    p.add_argument("--max-attempts", type=int, default=3)
    p.add_argument("--client-timeout-s", type=float, default=30.0)
    try:
        limits = limits_from_env()
    except ValueError as exc:
        p.error(str(exc))
    p.add_argument(
        "--max-capacity",
        type=int,
        default=limits["max_capacity"],
        help="most jobs in flight on one worker, whatever it advertises",
    )
    p.add_argument("--max-message-bytes", type=int, default=limits["max_message_bytes"])
    p.add_argument(
        "--max-frame-bytes",
        type=int,
        default=limits["max_frame_bytes"],
        help="ZMQ_MAXMSGSIZE: a peer sending a larger frame is disconnected",
    )
    p.add_argument("--keys", default=None, help=f"CURVE key directory (femdem keys); default ${zcurve.ENV_DIR}")
    p.add_argument("--insecure", action="store_true", help="no CURVE authentication (trusted networks only)")
    a = p.parse_args(argv)
    for name in ("max_capacity", "max_message_bytes", "max_frame_bytes"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    try:
        keys = zcurve.resolve("server", directory=a.keys, insecure=a.insecure)
    except zcurve.CurveKeyError as exc:
        p.error(f"--keys: {exc}")
    if keys is None and not (a.insecure or zcurve.is_insecure_env()):
        p.error(
            f"the broker needs CURVE keys: create them with 'femdem keys --out DIR' and pass --keys DIR "
            f"(or {zcurve.ENV_DIR}=DIR); --insecure turns authentication off"
        )
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    broker = Broker(
        a.frontend,
        a.backend,
        BrokerConfig(a.heartbeat_s, a.liveness, a.max_attempts, a.client_timeout_s, max_capacity=a.max_capacity),
        max_message_bytes=a.max_message_bytes,
        max_frame_bytes=a.max_frame_bytes,
        curve=keys,
    )
    log.info(
        "broker: clients at %s, workers at %s, %s",
        broker.frontend_url,
        broker.backend_url,
        "CURVE on" if keys is not None else "NO AUTHENTICATION (--insecure)",
    )
    try:
        broker.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
