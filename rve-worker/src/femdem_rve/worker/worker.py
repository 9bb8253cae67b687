"""The RVE worker's shell: a DEALER socket loop in one thread, job computation in others.

The protocol logic (registration, heartbeats, broker loss and reconnection, jobs, cancel, stop,
hostile input) is the pure state machine :mod:`femdem_rve.worker.worker_state`; this module only turns
socket messages, timers and job completions into its events and executes its actions (send
frames, queue a job for the compute threads, touch the health file, log). The socket thread
answers heartbeats, forwards results and watches the broker's liveness while the compute threads
run jobs (a DEM kernel compiled with numba ``nogil=True`` or ``time.sleep`` in ``noop`` releases
the GIL), so a worker busy in a long job never looks dead.

A compute thread hands each answer to the socket thread on its PAIR pipe (first frame: the job
id; then the encoded message; the id alone: the job was dropped unstarted) or, while more jobs are
queued behind it, leaves it for the socket loop's next turn (``result_delay_s``, see
:class:`~femdem_rve.worker.worker_state.WorkerConfig`), so that the compute thread starts its next job
without waiting for the GIL.

Write-behind (``write_behind=True``; off by default): a compute thread runs a ``dem`` job's DEM call
and hands the rest (:class:`~femdem_rve.worker.kinds.Deferred`: the check of P, the encoding and
``put`` of the trial snapshot, the result) to the writer thread, which passes the result on to the
socket thread only after the ``put`` returned, while the compute thread starts its next job. A
result therefore never leaves the worker before its snapshot is in the store (the driver may commit
the key it names at once); a failed write or check turns the result into a ``Failure``. It helps
only where a core is free for the writer: on a host whose cores are all busy (e.g. one worker per
core) the write then takes the DEM thread's core time, and in A/B runs on this loaded 2-core host
the map's wall time was 2-7 % longer with it (docs/performance.md), so it is not the default.

Stop (:meth:`Worker.request_stop`, SIGTERM in :func:`femdem_rve.worker.main`) and a broker's
``Cancel``: a running job stops at its DEM loop's next batch of steps
(:func:`femdem_rve.engine.run_steps` asks between batches of ``max(64, 10^6 / n)`` steps, ~50 ms for
400 discs). Snapshots are only ever written by the store's atomic ``put``, so an interrupted job
never leaves a half-written snapshot.

Hostile input on the socket: every message from the broker is decoded by the total decoder of
:mod:`femdem_protocol.wire`; a malformed one becomes a :class:`~femdem_rve.worker.worker_state.Malformed`
event (counted, logged at most once a minute by :class:`~femdem_protocol.peer_log.PeerLog`,
answered with an ``Error``). The DEALER socket sets ``ZMQ_MAXMSGSIZE`` (``max_frame_bytes``: a
larger frame disconnects the peer before it is allocated), a message over ``max_message_bytes`` is
dropped frame by frame, and with ``curve`` keys the socket is a CURVE client that talks only to the
broker holding the server key. An exception while handling one message (a bug) drops that message
(``stats["handler_errors"]``); the loop serves on.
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
from collections.abc import Callable, Mapping
from typing import Any

import zmq

from femdem_protocol import curve as zcurve
from femdem_protocol.messages import Failure, Job, Message
from femdem_protocol.peer_log import PeerLog
from femdem_protocol.store import SnapshotStore, open_store
from femdem_protocol.wire import ProtocolError, decode_many, encode

from . import worker_state as ws
from .kinds import Deferred, JobContext, JobFn, JobKindUnavailable, RetryableJobError, load_kinds
from .worker_state import WorkerConfig, WorkerState

__all__ = ["Worker", "WorkerConfig"]

log = logging.getLogger(__name__)


class Worker:
    """One worker process' service loop around :func:`femdem_rve.worker.worker_state.handle`.

    Parameters
    ----------
    config : the worker's settings (:class:`~femdem_rve.worker.worker_state.WorkerConfig`).
    store : store URL (``local:/path``, ``redis://HOST:PORT/0``), an open store, or ``None``.
    kinds : job-kind registry (default: production kinds + ``config.extra_kinds`` + env variable).
    context : ZeroMQ context (default: the process' shared one).
    """

    def __init__(self, config: WorkerConfig, store: str | SnapshotStore | None = None, *,
                 kinds: Mapping[str, JobFn] | None = None, context: zmq.Context | None = None) -> None:
        self.config = config
        self.store = open_store(store) if isinstance(store, str) else store
        self.name = config.name or f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:4]}"
        self.kinds = dict(kinds) if kinds is not None else load_kinds(config.extra_kinds)
        self.state = WorkerState(config, self.name, tuple(sorted(self.kinds)),
                                 host=socket.gethostname(), pid=os.getpid())
        self.ctx_job = JobContext(store=self.store, worker=self.name, trial_ttl_s=config.trial_ttl_s,
                                  write_behind=config.write_behind, before_compute=self._release_writes,
                                  cancelled=self._is_aborted)
        self._peer_log = PeerLog(log)
        self._health_warned = False
        self._zctx = context or zmq.Context.instance()
        self._tls = threading.local()  # per compute thread: .held, completions not yet handed on
        self._queue: queue.Queue[tuple[int, Job] | None] = queue.Queue()
        # finished jobs whose snapshot the writer thread stores before their result goes out
        self._writes: queue.Queue[tuple[Job, Deferred] | None] = queue.Queue()
        self._lock = threading.Lock()  # guards _generation, _running, _cancelled, _aborted
        self._generation = 0  # jobs queued under another generation are dropped unstarted
        self._running: set[str] = set()
        self._cancelled: set[str] = set()  # queued jobs the broker cancelled
        self._aborted: set[str] = set()  # running jobs cancelled: their DEM loop stops at its next batch
        self._abort_all = threading.Event()  # the stop's grace period is over: every running job stops
        self._trace_recv: dict[str, float] = {}  # job id -> receive time of a traced job
        self._t_sent = 0.0  # when a compute thread last handed a result to the socket thread
        self._turn_s = max(0.0, config.result_delay_s)  # loop turn while busy [s] (set by compute threads)
        self._pending: deque[tuple[str, Message]] = deque()  # answers left for the loop's next turn
        self._stop = threading.Event()
        self._stop_fed = False  # the stop request went to the state machine
        self._exit = False
        #: the executor of each action type
        self._execute_action: dict[type, Callable[[Any], ws.Event | None]] = {
            ws.SendFrames: self._send_frames, ws.Send: self._send_message, ws.Enqueue: self._enqueue,
            ws.RunInline: self._run_inline, ws.CancelJobs: self._cancel_jobs, ws.AbortAll: self._abort_all_jobs,
            ws.TakeQueued: self._take_queued_jobs, ws.TouchHealth: self._touch, ws.Log: self._log,
            ws.Connect: self._reconnect, ws.Exit: self._end,
        }
        self.sock: zmq.Socket | None = None
        self._poller = zmq.Poller()
        self._out: list[Any] = []
        self._job_stats = {"jobs_done": 0, "jobs_failed": 0}  # counted by the compute threads
        self._loop_stats = {"handler_errors": 0, "sends_dropped": 0}  # counted by the socket loop

    @property
    def stats(self) -> dict[str, int]:
        """Counters: jobs done and failed, reconnects, rejected and oversized messages, handler errors."""
        out = {"jobs_done": 0, "jobs_failed": 0, "reconnects": 0, "rejected_messages": 0,
               "oversized_dropped": 0}
        out.update(self._job_stats)
        out.update(self.state.stats)
        out.update(self._loop_stats)
        return out

    # --- control ---------------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask the loop to stop gracefully (safe from a signal handler)."""
        self._stop.set()

    def wait_stopped(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a stop request; True if one was made."""
        return self._stop.wait(timeout_s)

    def _is_aborted(self, job_id: str) -> bool:
        """Whether running job ``job_id`` is to stop now (asked by the DEM loop between batches)."""
        return self._abort_all.is_set() or job_id in self._aborted

    def touch_health(self) -> None:
        """Refresh the health file's mtime (create it if missing); errors are logged, never raised."""
        path = self.config.health_file
        if path is None:
            return
        try:
            with open(path, "a"):
                pass
            os.utime(path, None)
        except OSError as exc:
            if not self._health_warned:  # once: a probe will say the rest
                log.warning("cannot touch health file %s: %s", path, exc)
                self._health_warned = True

    # --- compute threads -------------------------------------------------------------------------

    def _compute(self, endpoint: str) -> None:
        out = self._zctx.socket(zmq.PAIR)
        out.setsockopt(zmq.LINGER, 1000)
        out.connect(endpoint)
        held: deque[tuple[Job, Deferred]] = deque()
        self._tls.held = held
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
                    dropped = generation != self._generation or job.id in self._cancelled
                    if dropped:
                        self._cancelled.discard(job.id)
                    else:
                        self._running.add(job.id)
                if dropped:
                    out.send_multipart([job.id.encode()])  # the loop forgets it
                    continue
                self._run_one(out, held, job)
        finally:
            self._release_writes()
            out.close()

    def _run_one(self, out: zmq.Socket, held: deque, job: Job) -> None:
        """Compute ``job`` and hand its answer on (or its completion to the writer thread)."""
        to_writer = sent = False
        t_job = time.perf_counter()
        try:
            msg = self._execute(job)
            # the socket loop's turn while busy: a third of a job, at most result_delay_s
            self._turn_s = min(self.config.result_delay_s, max(0.0005, (time.perf_counter() - t_job) / 3))
            if isinstance(msg, Deferred):
                # the writer thread stores the snapshot, then sends the result and ends the job's
                # bookkeeping; this thread goes on with the next job meanwhile. With a next job
                # queued, the writer is woken only when that job's DEM call starts
                # (JobContext.before_compute): woken now, it would compete for the GIL (and, on a
                # busy host, for this core) with the next job's start
                held.append((job, msg))
                to_writer = True
                if self._queue.empty():
                    self._release_writes()
            else:
                self._hand_over(out, job.id, msg)
                sent = True
        finally:
            if not to_writer:
                self._finish(job)
                if not sent:  # an exception that is not a job error escaped: the loop forgets the job
                    out.send_multipart([job.id.encode()])
                self._release_writes()  # a job that never reached its compute call

    def _release_writes(self) -> None:
        """Hand this compute thread's held completions to the writer thread."""
        held = getattr(self._tls, "held", None)
        while held:
            self._writes.put(held.popleft())

    def _hand_over(self, out: zmq.Socket, job_id: str, msg: Message) -> None:
        """Give an answer to the socket thread (see ``result_delay_s``)."""
        if self.config.result_delay_s > 0 and not self._queue.empty():
            # more work is queued here: leave the result for the socket thread's next turn
            # (<= result_delay_s) instead of waking it now, which would make the compute thread
            # wait for the GIL before its next job can start; the socket thread encodes it then,
            # while this thread computes
            self._pending.append((job_id, msg))
        else:
            out.send_multipart([job_id.encode(), *encode(msg)])  # the socket thread forwards it at once
        self._t_sent = time.perf_counter()
        # no wait for the socket thread to pass the result on. If the next job kills the process
        # before the result left, the broker blames the oldest unanswered job and re-runs both
        # alone as suspects, so the blame is corrected (broker state, "suspect").

    def _finish(self, job: Job) -> None:
        with self._lock:
            self._running.discard(job.id)
            self._aborted.discard(job.id)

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
                try:
                    try:
                        msg: Message = pending.complete()
                    except Exception as exc:  # a failed check or write: no result, a Failure
                        self._job_stats["jobs_done"] -= 1
                        msg = self._failure(job, exc)
                    self._hand_over(out, job.id, msg)
                finally:
                    self._finish(job)
        finally:
            out.close()

    def _execute(self, job: Job) -> Message | Deferred:
        try:
            t_start = time.perf_counter()
            result = self.kinds[job.kind](job, self.ctx_job)
            self._job_stats["jobs_done"] += 1
            if job.trace:  # perf_counter stamps [s] (bench)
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
        self._job_stats["jobs_failed"] += 1
        code = ("retryable" if isinstance(exc, RetryableJobError)
                else "unavailable" if isinstance(exc, JobKindUnavailable) else "error")
        log.warning("job %s (%s) failed: %s: %s", job.id, job.kind, type(exc).__name__, exc)
        return Failure(id=job.id, code=code, error=f"{type(exc).__name__}: {exc}",
                       retryable=isinstance(exc, RetryableJobError), attempt=job.attempt,
                       worker=self.name)

    # --- socket loop -----------------------------------------------------------------------------

    def run(self) -> None:
        """Serve until stopped; returns after the final Disconnect."""
        pairs = [self._start_thread(self._compute, f"compute-{i}") for i in range(self.config.compute_threads)]
        if self.config.write_behind:
            pairs.append(self._start_thread(self._writer, "writer"))
        try:
            self._feed(ws.Start(time.monotonic()))
            self._flush()
            while not self._exit:
                self._turn(pairs)
        finally:
            for _ in range(self.config.compute_threads):
                self._queue.put(None)
            self._writes.put(None)
            if self.sock is not None:
                self.sock.setsockopt(zmq.LINGER, 2000)
                self.sock.close()
                self.sock = None
            for pair in pairs:
                pair.close(0)

    def _turn(self, pairs: list[zmq.Socket]) -> None:
        """One turn of the loop: wait for messages (at most until the next timer), feed them, the
        answers of the compute threads, a stop request and the timers to the state machine, send."""
        timeout_s = ws.poll_timeout_s(self.state, time.monotonic(), self._turn_s)
        events = dict(self._poller.poll(int(timeout_s * 1000)))
        now = time.monotonic()
        self._forward_pending(now)
        if self.sock in events:
            self._drain_broker()
        for pair in pairs:
            if pair in events:
                self._forward_pipe(pair, now)
        if not self._stop_fed and self._stop.is_set():
            self._stop_fed = True
            self._feed(ws.StopRequested(now))
        self._feed(ws.Tick(now))
        self._flush()

    def _feed(self, event: ws.Event) -> None:
        """Apply ``event`` and execute its actions, and those of the events they answer with."""
        todo = [event]
        while todo:
            _, actions = ws.handle(self.state, todo.pop())
            for action in actions:
                reply = self._execute_action[type(action)](action)
                if reply is not None:
                    todo.append(reply)

    # --- actions (each returns the event that answers it, or None) ---------------------------------

    def _send_frames(self, action: ws.SendFrames) -> None:
        self._out.extend(action.frames)

    def _send_message(self, action: ws.Send) -> None:
        self._out.extend(encode(action.message))

    def _enqueue(self, action: ws.Enqueue) -> None:
        if action.job.trace:
            self._trace_recv[action.job.id] = time.perf_counter()
        self._queue.put((action.generation, action.job))

    def _run_inline(self, action: ws.RunInline) -> ws.Answered:
        """No I/O, no sleep: answered from the socket thread."""
        return ws.Answered(time.monotonic(), ((action.job.id, self._execute(action.job)),))

    def _cancel_jobs(self, action: ws.CancelJobs) -> None:
        with self._lock:
            # a running job is stopped too: its DEM loop asks between batches of steps
            self._aborted.update(j for j in action.jobs if j in self._running)
            self._cancelled.update(j for j in action.jobs if j not in self._running)

    def _abort_all_jobs(self, action: ws.AbortAll) -> None:
        self._abort_all.set()

    def _take_queued_jobs(self, action: ws.TakeQueued) -> ws.QueuedTaken:
        return ws.QueuedTaken(time.monotonic(), tuple(self._take_queued(action.generation)), action.purpose)

    def _touch(self, action: ws.TouchHealth) -> None:
        self.touch_health()

    def _log(self, action: ws.Log) -> None:
        if action.peer:
            self._peer_log.warn(action.peer, "%s", action.text)
        else:
            log.log(action.level, "%s", action.text)

    def _reconnect(self, action: ws.Connect) -> None:
        self._connect(action.identity)

    def _end(self, action: ws.Exit) -> None:
        self._flush()
        self._exit = True

    def _connect(self, identity: str) -> None:
        """A new DEALER socket to the broker (the old one, if any, closed with what it still held)."""
        if self.sock is not None:
            self._poller.unregister(self.sock)
            self.sock.close(0)
        self._out = []
        self.sock = self._zctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.IDENTITY, identity.encode())
        self.sock.setsockopt(zmq.SNDHWM, 100_000)
        self.sock.setsockopt(zmq.RCVHWM, 100_000)
        self.sock.setsockopt(zmq.MAXMSGSIZE, self.config.frame_limit_bytes)
        if self.config.curve is not None:
            zcurve.secure_client(self.sock, self.config.curve)
        self.sock.connect(self.config.broker)
        self._poller.register(self.sock, zmq.POLLIN)

    def _flush(self) -> None:
        """Send what this turn queued for the broker, in one multipart batch."""
        if self._out and self.sock is not None:
            try:  # never block: a DEALER whose connection libzmq dropped for good (e.g. after a frame
                # over ZMQ_MAXMSGSIZE) has no pipe, and a blocking send would hang the loop forever;
                # the liveness check then reconnects with a fresh socket
                self.sock.send_multipart(self._out, zmq.NOBLOCK)
            except zmq.Again:
                self._loop_stats["sends_dropped"] += 1
        self._out = []

    def _start_thread(self, target: Callable[[str], None], name: str) -> zmq.Socket:
        """Start a daemon thread running ``target(endpoint)``; the PAIR socket (registered with the
        poller) on which the socket loop receives what it sends."""
        endpoint = f"inproc://femdem-worker-{uuid.uuid4().hex}-{name}"
        pair = self._zctx.socket(zmq.PAIR)
        pair.setsockopt(zmq.LINGER, 0)
        pair.bind(endpoint)
        self._poller.register(pair, zmq.POLLIN)
        threading.Thread(target=target, args=(endpoint,), name=name, daemon=True).start()
        return pair

    def _forward_pending(self, now: float) -> None:
        """Answers the compute threads left for this turn (``result_delay_s``) go to the state machine."""
        if self._pending:
            answers = []
            while self._pending:
                answers.append(self._pending.popleft())
            self._feed(ws.Answered(now, tuple(answers)))

    def _forward_pipe(self, pair: zmq.Socket, now: float) -> None:
        """Every answer (or drop) waiting on a compute or writer thread's pipe goes to the state machine."""
        answers, dropped = [], []
        while True:
            try:
                frames = pair.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            job_id = bytes(frames[0]).decode()
            if len(frames) > 1:
                answers.append((job_id, frames[1:]))
            else:
                dropped.append(job_id)
        if answers:
            self._feed(ws.Answered(now, tuple(answers)))
        if dropped:
            self._feed(ws.Dropped(now, tuple(dropped)))

    def _take_queued(self, generation: int) -> list[str]:
        """Set the job generation and remove the unstarted jobs from the queue; their ids."""
        with self._lock:
            self._generation = generation
        ids: list[str] = []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return ids
            if item is None:
                self._queue.put(None)
                return ids
            ids.append(item[1].id)

    def _drain_broker(self) -> None:
        """Every message waiting on the broker socket goes to the state machine."""
        assert self.sock is not None
        limit = self.config.max_message_bytes
        while True:
            try:
                frames = self._recv()
            except zmq.Again:
                return
            now = time.monotonic()
            if frames is None:
                self._feed(ws.Malformed(now, "oversized", f"message exceeds the limit of {limit} bytes",
                                        oversized=True))
                continue
            for msg, _ in decode_many(frames, limit):
                try:
                    if isinstance(msg, ProtocolError):
                        self._feed(ws.Malformed(now, msg.code, str(msg), request_id=msg.request_id))
                    else:
                        self._feed(ws.Received(now, msg))
                except Exception:  # a bug, not the broker's input: drop this message, keep serving
                    self._loop_stats["handler_errors"] += 1
                    log.exception("worker: error handling %s (message dropped)", type(msg).__name__)

    def _recv(self) -> list[Any] | None:
        """One multipart message from the broker, frame by frame; None (its frames discarded as
        they arrive) once they add up to more than ``max_message_bytes``."""
        assert self.sock is not None
        limit = self.config.max_message_bytes
        frames = [self.sock.recv(zmq.NOBLOCK)]
        total = len(frames[0])
        over = total > limit
        while self.sock.getsockopt(zmq.RCVMORE):
            frame = self.sock.recv()  # the parts of a message arrive together: no wait here
            if not over:
                total += len(frame)
                over = total > limit
                if not over:
                    frames.append(frame)
        return None if over else frames
