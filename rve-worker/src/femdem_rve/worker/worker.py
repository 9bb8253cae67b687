"""The RVE worker's shell: a DEALER socket loop in one thread around the worker's state machine.

The protocol logic (registration, heartbeats both ways, broker loss and reconnection with backoff,
jobs, cancel, stop, hostile input) is the pure state machine
:mod:`femdem_rve.worker.worker_state`; the jobs are computed by the threads of
:class:`~femdem_rve.worker.executor.JobExecutor`. This module only turns socket messages, timers
and the executor's answers into events of the state machine and executes its actions (send frames,
queue a job on the executor, touch the health file, log). After the ZeroMQ guide's Paranoid Pirate
worker: a silent broker is left for a fresh connection with a new identity.

Stop (:meth:`Worker.request_stop`, SIGTERM in :func:`femdem_rve.worker.main`): unstarted jobs are
handed back at once, running ones are finished within ``grace_s`` and answered, then a final
``Disconnect`` hands back what still runs (its DEM loops stop at their next batch of steps).

Hostile input on the socket: every message from the broker is decoded by the total decoder of
:mod:`femdem_protocol.wire`; a malformed one becomes a
:class:`~femdem_rve.worker.worker_state.Malformed` event (counted, logged at most once a minute per
peer by :class:`~femdem_protocol.peer_log.PeerLog`, answered with an ``Error``). The DEALER socket
sets ``ZMQ_MAXMSGSIZE`` (``max_frame_bytes``: a larger frame disconnects the peer before it is
allocated), a message over ``max_message_bytes`` is dropped frame by frame, and with ``curve`` keys
the socket is a CURVE client that talks only to the broker holding the server key. An exception
while handling one message (a bug) drops that message (``stats["handler_errors"]``); the loop
serves on. Sends never block (a DEALER whose connection libzmq dropped has no pipe).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from typing import Any

import zmq

from femdem_protocol import curve as zcurve
from femdem_protocol.peer_log import PeerLog
from femdem_protocol.store import SnapshotStore, open_store
from femdem_protocol.wire import ProtocolError, decode_many, encode

from . import worker_state as ws
from .executor import JobExecutor
from .kinds import JobFn, load_kinds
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

    def __init__(
        self,
        config: WorkerConfig,
        store: str | SnapshotStore | None = None,
        *,
        kinds: Mapping[str, JobFn] | None = None,
        context: zmq.Context | None = None,
    ) -> None:
        self.config = config
        self.store = open_store(store) if isinstance(store, str) else store
        self.name = config.name or f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:4]}"
        self.kinds = dict(kinds) if kinds is not None else load_kinds(config.extra_kinds)
        self.state = WorkerState(
            config, self.name, tuple(sorted(self.kinds)), host=socket.gethostname(), pid=os.getpid()
        )
        self._zctx = context or zmq.Context.instance()
        self.executor = JobExecutor(config, self.kinds, self.store, self.name, self._zctx)
        self._peer_log = PeerLog(log)
        self._health_warned = False
        self._stop = threading.Event()
        self._stop_fed = False  # the stop request went to the state machine
        self._exit = False
        #: the executor of each action type
        self._execute_action: dict[type, Callable[[Any], ws.Event | None]] = {
            ws.SendFrames: self._send_frames,
            ws.Send: self._send_message,
            ws.Enqueue: self._enqueue,
            ws.RunInline: self._run_inline,
            ws.CancelJobs: self._cancel_jobs,
            ws.AbortAll: self._abort_all_jobs,
            ws.TakeQueued: self._take_queued_jobs,
            ws.TouchHealth: self._touch,
            ws.Log: self._log,
            ws.Connect: self._reconnect,
            ws.Exit: self._end,
        }
        self.sock: zmq.Socket | None = None
        self._poller = zmq.Poller()
        self._out: list[Any] = []
        self._loop_stats = {"handler_errors": 0, "sends_dropped": 0}  # counted by the socket loop

    @property
    def stats(self) -> dict[str, int]:
        """Counters: jobs done and failed, reconnects, rejected and oversized messages, handler errors."""
        out = {"jobs_done": 0, "jobs_failed": 0, "reconnects": 0, "rejected_messages": 0, "oversized_dropped": 0}
        out.update(self.executor.stats)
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

    @property
    def running(self) -> frozenset[str]:
        """Ids of the jobs being computed now."""
        return self.executor.running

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

    # --- socket loop -----------------------------------------------------------------------------

    def run(self) -> None:
        """Serve until stopped; returns after the final Disconnect."""
        pipes = self.executor.start(self._poller)
        try:
            self._feed(ws.Start(time.monotonic()))
            self._flush()
            while not self._exit:
                self._turn(pipes)
        finally:
            self.executor.stop()
            if self.sock is not None:
                self.sock.setsockopt(zmq.LINGER, 2000)
                self.sock.close()
                self.sock = None
            for pipe in pipes:
                pipe.close(0)

    def _turn(self, pipes: list[zmq.Socket]) -> None:
        """One turn of the loop: wait for messages (at most until the next timer), feed them, the
        answers of the compute threads, a stop request and the timers to the state machine, send."""
        timeout_s = ws.poll_timeout_s(self.state, time.monotonic(), self.executor.turn_s)
        events = dict(self._poller.poll(int(timeout_s * 1000)))
        now = time.monotonic()
        self._forward_pending(now)
        if self.sock in events:
            self._drain_broker()
        for pipe in pipes:
            if pipe in events:
                self._forward_pipe(pipe, now)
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
        self.executor.enqueue(action.job, action.generation)

    def _run_inline(self, action: ws.RunInline) -> ws.Answered:
        """No I/O, no sleep: answered from the socket thread."""
        return ws.Answered(time.monotonic(), ((action.job.id, self.executor.run_inline(action.job)),))

    def _cancel_jobs(self, action: ws.CancelJobs) -> None:
        self.executor.cancel(action.jobs)

    def _abort_all_jobs(self, action: ws.AbortAll) -> None:
        self.executor.abort_all()

    def _take_queued_jobs(self, action: ws.TakeQueued) -> ws.QueuedTaken:
        return ws.QueuedTaken(time.monotonic(), tuple(self.executor.take_queued(action.generation)), action.purpose)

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

    def _forward_pending(self, now: float) -> None:
        """Answers the compute threads left for this turn (``result_delay_s``) go to the state machine."""
        answers = self.executor.take_pending()
        if answers:
            self._feed(ws.Answered(now, tuple(answers)))

    def _forward_pipe(self, pipe: zmq.Socket, now: float) -> None:
        """Every answer (or drop) waiting on a compute or writer thread's pipe goes to the state machine."""
        answers, dropped = self.executor.read_pipe(pipe)
        if answers:
            self._feed(ws.Answered(now, tuple(answers)))
        if dropped:
            self._feed(ws.Dropped(now, tuple(dropped)))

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
                self._feed(
                    ws.Malformed(now, "oversized", f"message exceeds the limit of {limit} bytes", oversized=True)
                )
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
