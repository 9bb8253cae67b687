"""The stateless RVE worker: a DEALER socket loop in one thread, job computation in others.

The socket thread answers heartbeats, forwards results and watches the broker's liveness while the
compute threads run jobs (a DEM kernel compiled with numba ``nogil=True`` or ``time.sleep`` in
``noop`` releases the GIL), so a worker busy in a long job never looks dead. After the ZeroMQ
guide's Paranoid Pirate worker: if the broker is silent for ``heartbeat_s * liveness`` the worker
reconnects with a fresh identity (exponential backoff) and drops the jobs it had not started.

Write-behind (``write_behind=True``; off by default): a compute thread runs a ``dem`` job's DEM call
and hands the rest (:class:`~femdem_rve.worker.kinds.Deferred`: the check of P, the encoding and
``put`` of the trial snapshot, the result) to the writer thread, which passes the result on to the
socket thread only after the ``put`` returned, while the compute thread starts its next job. A
result therefore never leaves the worker before its snapshot is in the store (the driver may commit
the key it names at once); a failed write or check turns the result into a ``Failure``. It helps
only where a core is free for the writer: on a host whose cores are all busy (e.g. one worker per
core) the write then takes the DEM thread's core time, and in A/B runs on this loaded 2-core host
the map's wall time was 2-7 % longer with it (docs/performance.md), so it is not the default.

Stop (:meth:`Worker.request_stop`, SIGTERM in :func:`femdem_rve.worker.main`): unstarted jobs are
handed back at once (``Disconnect(final=False, handback=...)``), running ones (including those
whose snapshot is being written) are finished within ``grace_s`` and answered, then a final
``Disconnect`` is sent; once ``grace_s`` is over the running jobs are handed back and their DEM
loops stop at their next batch of steps. A broker's ``Cancel`` drops a job not started yet and
stops a running one the same way (:func:`femdem_rve.engine.run_steps` asks between batches of
``max(64, 10^6 / n)`` steps, ~50 ms for 400 discs). Snapshots are only ever written by the
store's atomic ``put``, so an interrupted job never leaves a half-written snapshot.

Hostile input on the socket: every message from the broker is decoded by the total decoder of
:mod:`femdem_protocol.wire`; a malformed one is counted (``stats["rejected_messages"]``), logged at
most once a minute (:class:`~femdem_protocol.peer_log.PeerLog`) and answered with an ``Error``. The
DEALER socket sets ``ZMQ_MAXMSGSIZE`` (``max_frame_bytes``: a larger frame disconnects the peer
before it is allocated), a message over ``max_message_bytes`` is dropped frame by frame, and with
``curve`` keys the socket is a CURVE client that talks only to the broker holding the server key.
"""
from __future__ import annotations

import logging
import os
import queue
import socket
import threading
import time
import uuid
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import zmq

from femdem_protocol import curve as zcurve
from femdem_protocol.messages import (Cancel, Disconnect, Error, Failure, Heartbeat, Job, Message,
                                      Ready)
from femdem_protocol.store import SnapshotStore, open_store
from femdem_protocol.peer_log import PeerLog
from femdem_protocol.wire import MAX_HEADER_BYTES, MAX_MESSAGE_BYTES, ProtocolError, decode_many, encode

from .kinds import (Deferred, JobContext, JobFn, JobKindUnavailable, RetryableJobError,
                    load_kinds)

__all__ = ["Worker"]

log = logging.getLogger(__name__)

#: a worker sends a heartbeat this long after its last results left [s]: the broker forwards a
#: result only once it hears from the worker again (a process that died right after a result may
#: have computed it with a damaged heap)
CHECK_AFTER_RESULTS_S = 0.001


def _is_instant(job: Job) -> bool:
    """A ``noop`` job without sleep and store I/O (broker benchmarks) runs inline in the socket
    thread: handing it to a compute thread would only measure the thread switch."""
    return (job.kind == "noop" and not job.params.get("sleep_s") and job.snapshot_key is None
            and job.trial_key is None)


class Worker:
    """One worker process' service loop.

    Parameters
    ----------
    broker : broker backend endpoint, e.g. ``tcp://HOST:PORT``.
    store : store URL (``local:/path``, ``redis://HOST:PORT/0``), an open store, or ``None``.
    threads : compute threads (jobs computed at once).
    prefetch : extra jobs queued beyond ``threads`` (credits = threads + prefetch).
    heartbeat_s, liveness : heartbeat interval [s]; the broker is dead after ``liveness`` silences.
    kinds : job-kind registry (default: production kinds + ``extra_kinds`` + env variable).
    grace_s : how long a stop waits for running jobs [s].
    health_file : path whose mtime the socket loop refreshes every ``heartbeat_s`` (liveness probe of
        docker-compose / k8s: the file is younger than a few heartbeats while the loop runs); None: none.
    result_delay_s : while jobs are queued behind a finished one, its result waits for the socket
        loop's next turn rather than waking it at once: waking it makes the compute thread wait for
        the GIL before its next job can start (~0.05 ms on an idle host, 1-2 ms on this loaded one).
        While busy the loop turns every third of the last job's duration, at most every
        ``result_delay_s`` [s] and at least every 0.5 ms, so a result waits less than a third of the
        job behind it and prefetched work never runs dry. The result of the last queued job is
        sent at once. 0: every result at once (and the loop turns only for messages and heartbeats).
    write_behind : complete ``dem`` jobs (checks, trial-snapshot write, result) in a writer thread,
        the result sent after the write (see the module docstring); False (default): in the
        compute thread.
    max_message_bytes, max_frame_bytes : limits of one message from the broker (all its frames;
        larger: dropped) and of one frame (``ZMQ_MAXMSGSIZE``; default ``max_message_bytes`` + 1 MiB).
    curve : CURVE keys (client half: the server's public key and this worker's keypair); None:
        plain TCP (only an ``--insecure`` broker accepts it).
    """

    def __init__(self, broker: str, store: str | SnapshotStore | None = None, *,
                 name: str | None = None, threads: int = 1, prefetch: int = 1,
                 heartbeat_s: float = 1.0, liveness: int = 3,
                 kinds: Mapping[str, JobFn] | None = None, extra_kinds: Sequence[str] = (),
                 grace_s: float = 30.0, reconnect_max_s: float = 5.0,
                 trial_ttl_s: float | None = 24 * 3600.0,
                 max_message_bytes: int = MAX_MESSAGE_BYTES, context: zmq.Context | None = None,
                 health_file: str | os.PathLike | None = None, result_delay_s: float = 0.005,
                 write_behind: bool = False, max_frame_bytes: int | None = None,
                 curve: zcurve.CurveKeys | None = None) -> None:
        self.broker = broker
        self.curve = curve
        self.max_frame_bytes = max_frame_bytes or max_message_bytes + MAX_HEADER_BYTES
        self._peer_log = PeerLog(log)
        self.health_file = os.fspath(health_file) if health_file else None
        self._last_touch = 0.0
        self._health_warned = False
        self.store = open_store(store) if isinstance(store, str) else store
        self.name = name or f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:4]}"
        self.threads = max(1, threads)
        self.capacity = self.threads + max(0, prefetch)
        self.heartbeat_s = heartbeat_s
        self.liveness = liveness
        self.kinds = dict(kinds) if kinds is not None else load_kinds(extra_kinds)
        self.grace_s = grace_s
        self.reconnect_max_s = reconnect_max_s
        self.max_message_bytes = max_message_bytes
        self.write_behind = bool(write_behind)
        self.ctx_job = JobContext(store=self.store, worker=self.name, trial_ttl_s=trial_ttl_s,
                                  write_behind=self.write_behind, before_compute=self._release_writes,
                                  cancelled=self._is_aborted)
        self._tls = threading.local()  # per compute thread: .held, completions not yet handed on
        self._zctx = context or zmq.Context.instance()
        self._queue: queue.Queue[tuple[int, Job] | None] = queue.Queue()
        # finished jobs whose snapshot the writer thread stores before their result goes out
        self._writes: queue.Queue[tuple[Job, Deferred] | None] = queue.Queue()
        self._lock = threading.Lock()
        self._running: set[str] = set()
        self._outstanding = 0  # jobs queued or running (under _lock)
        self._results_sent = self._results_forwarded = 0  # compute -> socket thread (under _lock)
        self._cancelled: set[str] = set()
        self._aborted: set[str] = set()  # running jobs cancelled: their DEM loop stops at its next batch
        self._abort_all = threading.Event()  # the stop's grace period is over: every running job stops
        self._trace_recv: dict[str, float] = {}  # job id -> receive time of a traced job
        self._t_sent = 0.0  # when a compute thread last handed a result to the socket thread
        self.result_delay_s = max(0.0, result_delay_s)
        self._turn_s = self.result_delay_s  # socket loop turn while busy [s] (set by the compute threads)
        self._pending: deque[Message] = deque()  # results left for the socket thread's next turn
        self._generation = 0
        self._check_due = False  # results were sent: a heartbeat follows on the next loop turn
        self._answered_inline = 0  # instant jobs answered by the socket thread itself
        self._stop = threading.Event()
        self._connections = 0
        self.sock: zmq.Socket | None = None
        self.stats = {"jobs_done": 0, "jobs_failed": 0, "reconnects": 0, "rejected_messages": 0,
                      "oversized_dropped": 0, "handler_errors": 0}

    # --- control ---------------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask the loop to stop gracefully (safe from a signal handler)."""
        self._stop.set()

    def _is_aborted(self, job_id: str) -> bool:
        """Whether running job ``job_id`` is to stop now (asked by the DEM loop between batches)."""
        return self._abort_all.is_set() or job_id in self._aborted

    def wait_stopped(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a stop request; True if one was made."""
        return self._stop.wait(timeout_s)

    def touch_health(self, now: float | None = None) -> None:
        """Refresh the health file's mtime (create it if missing); errors are logged, never raised."""
        if self.health_file is None:
            return
        self._last_touch = time.monotonic() if now is None else now
        try:
            with open(self.health_file, "a"):
                pass
            os.utime(self.health_file, None)
        except OSError as exc:
            if not self._health_warned:  # once: a probe will say the rest
                log.warning("cannot touch health file %s: %s", self.health_file, exc)
                self._health_warned = True

    # --- compute threads -------------------------------------------------------------------------

    def _compute(self, endpoint: str) -> None:
        out = self._zctx.socket(zmq.PAIR)
        out.setsockopt(zmq.LINGER, 1000)
        out.connect(endpoint)
        self._tls.held = held = deque()
        try:
            while True:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    self._release_writes()  # nothing to start: the writer may run at once
                    item = self._queue.get()
                if item is None:
                    self._release_writes()
                    return
                generation, job = item
                with self._lock:
                    if generation != self._generation or job.id in self._cancelled:
                        self._cancelled.discard(job.id)
                        self._outstanding -= 1
                        continue
                    self._running.add(job.id)
                to_writer = sent = False
                t_job = time.perf_counter()
                try:
                    msg = self._execute(job)
                    # the socket loop's turn while busy: a third of a job, at most result_delay_s
                    self._turn_s = min(self.result_delay_s, max(0.0005, (time.perf_counter() - t_job) / 3))
                    if isinstance(msg, Deferred):
                        # the writer thread stores the snapshot, then sends the result and ends the
                        # job's bookkeeping; this thread goes on with the next job meanwhile. With
                        # a next job queued, the writer is woken only when that job's DEM call
                        # starts (JobContext.before_compute): woken now, it would compete for the
                        # GIL (and, on a busy host, for this core) with the next job's start
                        held.append((job, msg))
                        to_writer = True
                        if self._queue.empty():
                            self._release_writes()
                    else:
                        self._hand_over(out, msg)
                        sent = True
                finally:
                    if not to_writer:
                        self._finish(job, sent)
                        self._release_writes()  # a job that never reached its compute call
        finally:
            self._release_writes()
            out.close()

    def _release_writes(self) -> None:
        """Hand this compute thread's held completions to the writer thread."""
        held = getattr(self._tls, "held", None)
        while held:
            self._writes.put(held.popleft())

    def _hand_over(self, out: zmq.Socket, msg: Message) -> None:
        """Give a result to the socket thread (see ``result_delay_s``)."""
        if self.result_delay_s > 0 and not self._queue.empty():
            # more work is queued here: leave the result for the socket thread's next turn
            # (<= result_delay_s) instead of waking it now, which would make the compute thread
            # wait for the GIL before its next job can start; the socket thread encodes it then,
            # while this thread computes
            self._pending.append(msg)
        else:
            out.send_multipart(encode(msg))  # the socket thread forwards it at once
        self._t_sent = time.perf_counter()
        # no wait for the socket thread to pass the result on. If the next job kills the process
        # before the result left, the broker blames the oldest unanswered job and re-runs both
        # alone as suspects, so the blame is corrected (broker_state, "suspect").

    def _finish(self, job: Job, sent: bool) -> None:
        with self._lock:
            self._running.discard(job.id)
            self._aborted.discard(job.id)
            self._outstanding -= 1
            self._results_sent += sent

    def _writer(self, endpoint: str) -> None:
        """Writer thread: complete each :class:`Deferred` job (its snapshot stored), send its result."""
        out = self._zctx.socket(zmq.PAIR)
        out.setsockopt(zmq.LINGER, 1000)
        out.connect(endpoint)
        try:
            while True:
                item = self._writes.get()
                if item is None:
                    return
                job, pending = item
                sent = False
                try:
                    try:
                        msg: Message = pending.complete()
                    except Exception as exc:  # a failed check or write: no result, a Failure
                        self.stats["jobs_done"] -= 1
                        msg = self._failure(job, exc)
                    self._hand_over(out, msg)
                    sent = True
                finally:
                    self._finish(job, sent)
        finally:
            out.close()

    def _execute(self, job: Job) -> Message | Deferred:
        try:
            t_start = time.perf_counter()
            result = self.kinds[job.kind](job, self.ctx_job)
            self.stats["jobs_done"] += 1
            if job.params.get("_trace"):  # perf_counter stamps [s] (bench)
                if isinstance(result, Deferred):
                    trace = result.trace
                else:
                    trace = result.info.setdefault("trace", {}) if isinstance(result.info, dict) else None
                if trace is not None:
                    trace.update(recv=self._trace_recv.pop(job.id, t_start), dequeued=t_start,
                                 done=time.perf_counter(), prev_sent=self._t_sent)
            return result
        except Exception as exc:  # every job error becomes a Failure, the worker keeps serving
            return self._failure(job, exc)

    def _failure(self, job: Job, exc: Exception) -> Failure:
        self.stats["jobs_failed"] += 1
        code = ("retryable" if isinstance(exc, RetryableJobError)
                else "unavailable" if isinstance(exc, JobKindUnavailable) else "error")
        log.warning("job %s (%s) failed: %s: %s", job.id, job.kind, type(exc).__name__, exc)
        return Failure(id=job.id, code=code, error=f"{type(exc).__name__}: {exc}",
                       retryable=isinstance(exc, RetryableJobError), attempt=job.attempt,
                       worker=self.name)

    # --- socket loop -----------------------------------------------------------------------------

    def _connect(self) -> None:
        if self.sock is not None:
            self._poller.unregister(self.sock)
            self.sock.close(0)
        self._connections += 1
        with self._lock:
            self._generation += 1  # jobs queued for an earlier connection are dropped
        self.sock = self._zctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.IDENTITY, f"{self.name}/{self._connections}".encode())
        self.sock.setsockopt(zmq.SNDHWM, 100_000)
        self.sock.setsockopt(zmq.RCVHWM, 100_000)
        self.sock.setsockopt(zmq.MAXMSGSIZE, self.max_frame_bytes)
        if self.curve is not None:
            zcurve.secure_client(self.sock, self.curve)
        self.sock.connect(self.broker)
        self._poller.register(self.sock, zmq.POLLIN)
        self._out = []
        self._send_ready()
        self._flush()
        self._last_recv = time.monotonic()

    def _send_ready(self) -> None:
        self._send(Ready(worker=self.name, capacity=self.capacity, threads=self.threads,
                         kinds=sorted(self.kinds), host=socket.gethostname(), pid=os.getpid()))

    def _send(self, msg: Message | None = None, frames: list[Any] | None = None) -> None:
        """Queue a message for the broker; :meth:`_flush` sends the batch once per loop turn."""
        self._out.extend(frames if frames is not None else encode(msg))

    def _flush(self) -> None:
        if self._out and self.sock is not None:
            try:  # never block: a DEALER whose connection libzmq dropped for good (e.g. after a frame
                # over ZMQ_MAXMSGSIZE) has no pipe, and a blocking send would hang the loop forever;
                # the liveness check then reconnects with a fresh socket
                self.sock.send_multipart(self._out, zmq.NOBLOCK)
                self._last_send = time.monotonic()
            except zmq.Again:
                self.stats["sends_dropped"] = self.stats.get("sends_dropped", 0) + 1
        self._out = []

    def run(self) -> None:
        """Serve until stopped; returns after the final Disconnect."""
        self._poller = zmq.Poller()
        pairs = []
        workers = []
        for i in range(self.threads):
            pair, t = self._start_thread(self._compute, f"compute-{i}")
            pairs.append(pair)
            workers.append(t)
        if self.write_behind:
            pair, _ = self._start_thread(self._writer, "writer")
            pairs.append(pair)
        self._last_send = 0.0
        self._out: list[Any] = []
        self.touch_health()
        self._connect()
        backoff = self.heartbeat_s
        draining_since: float | None = None
        try:
            while True:
                with self._lock:
                    busy = self.result_delay_s > 0 and (self._outstanding > 0 or bool(self._pending))
                timeout_s = min(self.heartbeat_s / 2, self._turn_s) if busy else self.heartbeat_s / 2
                if self._check_due:  # results went out last turn: say soon that this process lives on
                    timeout_s = min(timeout_s, CHECK_AFTER_RESULTS_S)
                events = dict(self._poller.poll(timeout_s * 1000))
                with self._lock:
                    answered = self._results_forwarded
                sent_inline = self._answered_inline
                self._forward_results(None)
                if self.sock in events:
                    self._drain_broker()
                    backoff = self.heartbeat_s
                for pair in pairs:
                    if pair in events:
                        self._forward_results(pair)
                with self._lock:
                    answered = self._results_forwarded != answered or self._answered_inline != sent_inline
                if answered:
                    self._check_due = True
                elif self._check_due:
                    # the broker holds results until it hears from their worker again (broker_state,
                    # hold_results): any message a turn after them is that word, a heartbeat if none
                    self._check_due = False
                    if not self._out:
                        self._send(Heartbeat())
                self._flush()
                now = time.monotonic()
                if self._stop.is_set():
                    if draining_since is None:
                        draining_since = now
                        self._send(Disconnect(reason="worker stopping", handback=self._take_queued(),
                                              final=False))
                    with self._lock:
                        running = sorted(self._running)
                        idle = self._outstanding == 0
                    if idle:  # a result sent just before the last job ended may still be in its pipe
                        self._forward_results(None)
                        for pair in pairs:
                            self._forward_results(pair)
                        with self._lock:
                            idle = self._results_forwarded == self._results_sent
                    if idle or now - draining_since > self.grace_s:
                        if not idle:  # flush results that arrived meanwhile, hand back the rest
                            self._abort_all.set()  # their DEM loops stop at the next batch
                            log.warning("grace %.1f s over: handing back %s", self.grace_s, running)
                        self._send(Disconnect(reason="worker stopped", handback=running, final=True))
                        self._flush()
                        return
                if now - self._last_send >= self.heartbeat_s:
                    self._send(Heartbeat())
                if now - self._last_touch >= self.heartbeat_s:
                    self.touch_health(now)
                self._flush()
                if now - self._last_recv > self.heartbeat_s * self.liveness and draining_since is None:
                    log.warning("broker %s silent for %.1f s: reconnecting in %.1f s", self.broker,
                                now - self._last_recv, backoff)
                    self.stats["reconnects"] += 1
                    self._take_queued()
                    time.sleep(backoff)
                    backoff = min(2 * backoff, self.reconnect_max_s)
                    self._connect()
        finally:
            for _ in workers:
                self._queue.put(None)
            self._writes.put(None)
            if self.sock is not None:
                self.sock.setsockopt(zmq.LINGER, 2000)
                self.sock.close()
                self.sock = None
            for pair in pairs:
                pair.close(0)

    def _start_thread(self, target, name: str) -> tuple[zmq.Socket, threading.Thread]:
        """A daemon thread running ``target(endpoint)`` and the PAIR socket (registered with the
        poller) on which the socket loop receives what it sends."""
        endpoint = f"inproc://femdem-worker-{uuid.uuid4().hex}-{name}"
        pair = self._zctx.socket(zmq.PAIR)
        pair.setsockopt(zmq.LINGER, 0)
        pair.bind(endpoint)
        self._poller.register(pair, zmq.POLLIN)
        t = threading.Thread(target=target, args=(endpoint,), name=name, daemon=True)
        t.start()
        return pair, t

    def _forward_results(self, pair: zmq.Socket | None) -> None:
        """Queue every result waiting on a compute thread's pipe (``pair``) or, with ``None``, left
        by the compute threads in ``_pending``, for the broker."""
        if pair is None:
            while self._pending:
                self._send(self._pending.popleft())
                with self._lock:
                    self._results_forwarded += 1
            return
        while True:
            try:
                frames = pair.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return
            self._send(frames=frames)
            with self._lock:
                self._results_forwarded += 1

    def _take_queued(self) -> list[str]:
        """Remove unstarted jobs from the queue and return their ids."""
        ids = []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return ids
            if item is None:
                self._queue.put(None)
                return ids
            with self._lock:
                self._outstanding -= 1
            ids.append(item[1].id)

    def _drain_broker(self) -> None:
        assert self.sock is not None
        while True:
            try:
                frames = self._recv()
            except zmq.Again:
                return
            self._last_recv = time.monotonic()
            if frames is None:
                self.stats["oversized_dropped"] += 1
                self._reject(ProtocolError(f"message exceeds the limit of {self.max_message_bytes} bytes",
                                           code="oversized"))
                continue
            for msg, _ in decode_many(frames, self.max_message_bytes):
                if isinstance(msg, ProtocolError):
                    self._reject(msg)
                    continue
                try:
                    self._on_message(msg)
                except Exception:  # a bug, not the broker's input: drop this message, keep serving
                    self.stats["handler_errors"] += 1
                    log.exception("worker: error handling %s %r (message dropped)", msg.op, msg.id)

    def _recv(self) -> list[Any] | None:
        """One multipart message from the broker, frame by frame; None (its frames discarded as
        they arrive) once they add up to more than ``max_message_bytes``."""
        frames = [self.sock.recv(zmq.NOBLOCK)]
        total = len(frames[0])
        over = total > self.max_message_bytes
        while self.sock.getsockopt(zmq.RCVMORE):
            frame = self.sock.recv()  # the parts of a message arrive together: no wait here
            if not over:
                total += len(frame)
                over = total > self.max_message_bytes
                if not over:
                    frames.append(frame)
        return None if over else frames

    def _reject(self, exc: ProtocolError) -> None:
        self.stats["rejected_messages"] += 1
        self._peer_log.warn("broker", "rejected message from the broker: %s", exc)
        self._send(Error(id=exc.request_id, code=exc.code, message=str(exc)[:1000]))

    def _on_message(self, msg: Message) -> None:
        if isinstance(msg, Job):
            if self._stop.is_set():
                self._send(Disconnect(reason="worker stopping", handback=[msg.id], final=False))
            elif msg.kind not in self.kinds:
                self._send(Failure(id=msg.id, code="unknown_kind", attempt=msg.attempt, worker=self.name,
                                   error=f"job kind {msg.kind!r} is not registered on worker "
                                         f"{self.name} (known: {sorted(self.kinds)})"))
            elif _is_instant(msg):
                self._send(self._execute(msg))  # no I/O, no sleep: answer from the socket thread
                self._answered_inline += 1
            else:
                if msg.params.get("_trace"):
                    self._trace_recv[msg.id] = time.perf_counter()
                with self._lock:
                    generation = self._generation
                    self._outstanding += 1
                self._queue.put((generation, msg))
        elif isinstance(msg, Cancel):
            with self._lock:
                self._cancelled.update(j for j in msg.jobs if j not in self._running)
                # a running job is stopped too: its DEM loop asks between batches of steps
                self._aborted.update(j for j in msg.jobs if j in self._running)
        elif isinstance(msg, Disconnect):
            log.info("broker asks to re-register: %s", msg.reason)
            with self._lock:
                self._generation += 1
            self._take_queued()
            self._send_ready()
        elif isinstance(msg, Heartbeat):
            pass
        elif isinstance(msg, Error):
            log.warning("broker reports error %s: %s", msg.code, msg.message)
        else:
            self._send(Error(id=msg.id, code="unexpected",
                             message=f"op {msg.op!r} is not accepted by a worker"))
