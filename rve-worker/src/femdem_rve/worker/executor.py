"""The threads that compute a worker's jobs: compute threads and, with write-behind, a writer thread.

The socket loop (:mod:`femdem_rve.worker.worker`) queues jobs here (:meth:`JobExecutor.enqueue`)
and reads the answers back from one PAIR pipe per thread (:meth:`JobExecutor.read_pipe`; first
frame the job id, then the encoded answer; the id alone: the job was dropped unstarted, cancelled
or queued for an older generation) or, while more jobs are queued behind a finished one, from
:meth:`JobExecutor.take_pending` on its next turn (``result_delay_s``): waking the socket thread at
once would make the compute thread wait for the GIL before its next job can start. A DEM kernel
compiled with numba ``nogil=True`` (or ``time.sleep`` in ``noop``) releases the GIL, so the socket
loop keeps answering heartbeats while a job runs.

Write-behind (``write_behind=True``; off by default): a compute thread runs a ``dem`` job's DEM call
and hands the rest (:class:`~femdem_rve.worker.kinds.Deferred`: the check of P, the encoding and
``put`` of the trial snapshot, the result) to the writer thread, which passes the result on to the
socket thread only after the ``put`` returned, while the compute thread starts its next job. A
result therefore never leaves the worker before its snapshot is in the store (the driver may commit
the key it names at once); a failed write or check turns the result into a ``Failure``. It helps
only where a core is free for the writer: on a host whose cores are all busy (e.g. one worker per
core) the write then takes the DEM thread's core time, and in A/B runs on this loaded 2-core host
the map's wall time was 2-7 % longer with it (docs/performance.md), so it is not the default.

Cancel (:meth:`JobExecutor.cancel`) drops a job not started yet and stops a running one at its DEM
loop's next batch of steps (:func:`femdem_rve.engine.run_steps` asks between batches of
``max(64, 10^6 / n)`` steps, ~50 ms for 400 discs), as :meth:`JobExecutor.abort_all` does for every
running job once a stop's grace is over. Snapshots are only ever written by the store's atomic
``put``, so an interrupted job never leaves a half-written snapshot.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Mapping

import zmq

from femdem_protocol.messages import Failure, Job, Message
from femdem_protocol.store import SnapshotStore
from femdem_protocol.wire import encode

from .kinds import Deferred, JobContext, JobFn, JobKindUnavailable, RetryableJobError
from .worker_state import WorkerConfig

__all__ = ["JobExecutor"]

log = logging.getLogger(__name__)


class JobExecutor:
    """A worker's compute threads (``config.threads``) and, with ``config.write_behind``, its writer thread.

    Parameters
    ----------
    config : the worker's settings (threads, write_behind, result_delay_s, trial_ttl_s).
    kinds : job-kind registry (``kind -> fn(job, ctx)``).
    store : the snapshot store the kinds read and write, or None.
    name : the worker's name (in every answer).
    context : ZeroMQ context of the pipes to the socket loop.
    """

    def __init__(
        self,
        config: WorkerConfig,
        kinds: Mapping[str, JobFn],
        store: SnapshotStore | None,
        name: str,
        context: zmq.Context,
    ) -> None:
        self.config = config
        self.kinds = kinds
        self.name = name
        self.ctx_job = JobContext(
            store=store,
            worker=name,
            trial_ttl_s=config.trial_ttl_s,
            write_behind=config.write_behind,
            before_compute=self._release_writes,
            cancelled=self._is_aborted,
        )
        self._zctx = context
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
        #: the socket loop's turn while busy [s]: a third of the last job, at most result_delay_s
        self.turn_s = max(0.0, config.result_delay_s)
        self._pending: deque[tuple[str, Message]] = deque()  # answers left for the loop's next turn
        self.stats = {"jobs_done": 0, "jobs_failed": 0}

    # --- used by the socket loop -----------------------------------------------------------------

    def start(self, poller: zmq.Poller) -> list[zmq.Socket]:
        """Start the threads; the pipes (registered with ``poller``) on which their answers arrive."""
        pipes = [self._start_thread(self._compute, f"compute-{i}", poller) for i in range(self.config.compute_threads)]
        if self.config.write_behind:
            pipes.append(self._start_thread(self._writer, "writer", poller))
        return pipes

    def stop(self) -> None:
        """Let the threads end once their current job is done (daemon threads: no join)."""
        for _ in range(self.config.compute_threads):
            self._queue.put(None)
        self._writes.put(None)

    @property
    def running(self) -> frozenset[str]:
        """Ids of the jobs being computed now."""
        with self._lock:
            return frozenset(self._running)

    def enqueue(self, job: Job, generation: int) -> None:
        """Queue ``job`` for the compute threads (dropped unstarted if ``generation`` is old by then)."""
        if job.trace:
            self._trace_recv[job.id] = time.perf_counter()
        self._queue.put((generation, job))

    def run_inline(self, job: Job) -> Message:
        """Compute an instant job in the calling thread (no I/O, no sleep); its answer."""
        msg = self._execute(job)
        return msg.complete() if isinstance(msg, Deferred) else msg

    def cancel(self, job_ids: tuple[str, ...]) -> None:
        """Drop these jobs if not started yet; stop them if running."""
        with self._lock:
            # a running job is stopped too: its DEM loop asks between batches of steps
            self._aborted.update(j for j in job_ids if j in self._running)
            self._cancelled.update(j for j in job_ids if j not in self._running)

    def abort_all(self) -> None:
        """Stop every running job at its next batch of steps (a stop's grace is over)."""
        self._abort_all.set()

    def take_queued(self, generation: int) -> list[str]:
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

    def take_pending(self) -> list[tuple[str, Message]]:
        """The answers the threads left for this turn of the socket loop: ``(job id, message)``."""
        answers = []
        while self._pending:
            answers.append(self._pending.popleft())
        return answers

    @staticmethod
    def read_pipe(pipe: zmq.Socket) -> tuple[list[tuple[str, list]], list[str]]:
        """Everything waiting on one thread's pipe: answers ``(job id, frames)`` and dropped job ids."""
        answers: list[tuple[str, list]] = []
        dropped: list[str] = []
        while True:
            try:
                frames = pipe.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return answers, dropped
            job_id = bytes(frames[0]).decode()
            if len(frames) > 1:
                answers.append((job_id, frames[1:]))
            else:
                dropped.append(job_id)

    def _start_thread(self, target: Callable[[str], None], name: str, poller: zmq.Poller) -> zmq.Socket:
        endpoint = f"inproc://femdem-worker-{uuid.uuid4().hex}-{name}"
        pipe = self._zctx.socket(zmq.PAIR)
        pipe.setsockopt(zmq.LINGER, 0)
        pipe.bind(endpoint)
        poller.register(pipe, zmq.POLLIN)
        threading.Thread(target=target, args=(endpoint,), name=name, daemon=True).start()
        return pipe

    def _is_aborted(self, job_id: str) -> bool:
        """Whether running job ``job_id`` is to stop now (asked by the DEM loop between batches)."""
        return self._abort_all.is_set() or job_id in self._aborted

    # --- the threads -----------------------------------------------------------------------------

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
            self.turn_s = min(self.config.result_delay_s, max(0.0005, (time.perf_counter() - t_job) / 3))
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
                        self.stats["jobs_done"] -= 1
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
            self.stats["jobs_done"] += 1
            if job.trace:  # perf_counter stamps [s] (bench)
                if isinstance(result, Deferred):
                    trace = result.trace
                else:
                    trace = result.info.setdefault("trace", {}) if isinstance(result.info, dict) else None
                if trace is not None:
                    trace.update(
                        recv=self._trace_recv.pop(job.id, t_start),
                        dequeued=t_start,
                        done=time.perf_counter(),
                        prev_sent=self._t_sent,
                    )
            return result
        except Exception as exc:  # every job error becomes a Failure, the worker keeps serving
            return self._failure(job, exc)

    def _failure(self, job: Job, exc: Exception) -> Failure:
        self.stats["jobs_failed"] += 1
        code = (
            "retryable"
            if isinstance(exc, RetryableJobError)
            else "unavailable"
            if isinstance(exc, JobKindUnavailable)
            else "error"
        )
        log.warning("job %s (%s) failed: %s: %s", job.id, job.kind, type(exc).__name__, exc)
        return Failure(
            id=job.id,
            code=code,
            error=f"{type(exc).__name__}: {exc}",
            retryable=isinstance(exc, RetryableJobError),
            attempt=job.attempt,
            worker=self.name,
        )
