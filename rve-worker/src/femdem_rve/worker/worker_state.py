"""The worker's protocol logic as a pure state machine: ``handle(state, event) -> (state, actions)``.

No sockets, no threads, no clock: every event carries ``now`` [s, monotonic] and every effect is
returned as an action, so the rules below are unit-tested without a network
(``tests/rve/test_worker_state.py``), as the broker's are (:mod:`femdem_protocol.broker.state`).
The thin shell :class:`femdem_rve.worker.worker.Worker` turns socket messages, timers and job
completions into events and executes the actions (frames to send, jobs for the compute threads,
the health file, log lines). ``handle`` updates ``state`` in place and returns it (the broker's
convention: the socket loop owns the one state object).

Rules (after the ZeroMQ guide's Paranoid Pirate worker):

* registration: :class:`Start` connects (identity ``name/1``) and announces the worker with a
  ``Ready`` (``capacity = threads + prefetch`` credits); a broker's ``Disconnect`` ("register
  again") drops the jobs not started yet and sends a new ``Ready``;
* heartbeats both ways: every message from the broker proves it alive; the worker sends a
  ``Heartbeat`` when it sent nothing for ``heartbeat_s``, and one right after results went out
  (the broker forwards a result only once it hears from its worker again, ``hold_results``);
* broker loss: silent for ``heartbeat_s * liveness``, the broker is dead: the unstarted jobs are
  dropped and, after a backoff (``heartbeat_s``, doubled per silent reconnection up to
  ``reconnect_max_s``; reset by any message), the worker reconnects with a fresh identity
  (``name/2``, ...) and a new ``Ready``. Messages that arrive meanwhile on the old connection are
  ignored; results finished meanwhile are sent after the new ``Ready``;
* jobs: a known kind is queued for the compute threads (:class:`Enqueue`), an instant one
  (``noop`` without sleep and store I/O) is run in the socket thread (:class:`RunInline`), an
  unknown kind is answered with ``Failure(code="unknown_kind")``; every job handed on stays
  *outstanding* until its answer (:class:`Answered`) or its drop (:class:`Dropped`) is reported;
* cancel: the broker's ``Cancel`` drops outstanding jobs not started yet and stops running ones
  (:class:`CancelJobs`; the shell knows which have started);
* stop (:class:`StopRequested`): the unstarted jobs are handed back at once
  (``Disconnect(final=False, handback=...)``), jobs arriving later too; once nothing is
  outstanding, or ``grace_s`` after the stop, a final ``Disconnect`` hands back what still runs
  (:class:`AbortAll` stops it) and the loop ends (:class:`Exit`);
* hostile input: a message the wire decoder rejects (:class:`Malformed`, also for one over
  ``max_message_bytes``) is counted, logged (rate-limited per peer by the shell) and answered with
  an ``Error``; an op a worker does not accept is answered with ``Error(code="unexpected")``;
  nothing the broker sends raises here.
"""

from __future__ import annotations

import enum
import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from femdem_protocol.messages import Cancel, Disconnect, Error, Failure, Heartbeat, Job, Message, Ready
from femdem_protocol.wire import MAX_HEADER_BYTES, MAX_MESSAGE_BYTES

if TYPE_CHECKING:
    from femdem_protocol.curve import CurveKeys

__all__ = [
    "CHECK_AFTER_RESULTS_S",
    "WorkerConfig",
    "Phase",
    "WorkerState",
    "Start",
    "Received",
    "Malformed",
    "Answered",
    "Dropped",
    "QueuedTaken",
    "StopRequested",
    "Tick",
    "Event",
    "Connect",
    "Send",
    "SendFrames",
    "Enqueue",
    "RunInline",
    "CancelJobs",
    "AbortAll",
    "TakeQueued",
    "TouchHealth",
    "Log",
    "Exit",
    "Action",
    "handle",
    "is_instant",
    "poll_timeout_s",
]

#: a worker sends a heartbeat this long after its last results left [s]: the broker forwards a
#: result only once it hears from the worker again (a process that died right after a result may
#: have computed it with a damaged heap)
CHECK_AFTER_RESULTS_S = 0.001


@dataclass(frozen=True)
class WorkerConfig:
    """Everything a worker process is configured with (``python -m femdem_rve.worker`` options).

    Parameters
    ----------
    broker : broker backend endpoint, e.g. ``tcp://HOST:PORT``.
    name : worker name (default: ``host-pid-random``, chosen by the shell).
    threads : compute threads (jobs computed at once).
    prefetch : extra jobs queued beyond ``threads`` (credits = threads + prefetch).
    heartbeat_s, liveness : heartbeat interval [s]; the broker is dead after ``liveness`` silences.
    grace_s : how long a stop waits for running jobs [s].
    reconnect_max_s : longest backoff before a reconnection [s].
    trial_ttl_s : expiry of trial snapshots in stores that support it [s]; None: never.
    max_message_bytes, max_frame_bytes : limits of one message from the broker (all its frames;
        larger: dropped) and of one frame (``ZMQ_MAXMSGSIZE``; None: ``max_message_bytes`` plus
        the largest header).
    health_file : path whose mtime is refreshed every ``heartbeat_s`` (container liveness probe);
        None: none.
    result_delay_s : while jobs are queued behind a finished one, its result waits for the socket
        loop's next turn rather than waking it at once (waking it makes the compute thread wait
        for the GIL before its next job can start: ~0.05 ms on an idle host, 1-2 ms on a loaded
        one). While busy the loop turns every third of the last job's duration, at most every
        ``result_delay_s`` [s] and at least every 0.5 ms, so a result waits less than a third of
        the job behind it and prefetched work never runs dry. 0: every result at once.
    write_behind : complete ``dem`` jobs (checks, trial-snapshot write, result) in a writer
        thread, each result sent after its write (see :mod:`femdem_rve.worker.worker`).
    extra_kinds : test-only job-kind modules merged into the registry
        (:func:`femdem_rve.worker.kinds.load_kinds`).
    curve : CURVE keys (client half); None: plain TCP (only an ``--insecure`` broker accepts it).
    """

    broker: str
    name: str | None = None
    threads: int = 1
    prefetch: int = 1
    heartbeat_s: float = 1.0
    liveness: int = 3
    grace_s: float = 30.0
    reconnect_max_s: float = 5.0
    trial_ttl_s: float | None = 24 * 3600.0
    max_message_bytes: int = MAX_MESSAGE_BYTES
    max_frame_bytes: int | None = None
    health_file: str | None = None
    result_delay_s: float = 0.005
    write_behind: bool = False
    extra_kinds: tuple[str, ...] = ()
    curve: CurveKeys | None = None

    @property
    def compute_threads(self) -> int:
        """Compute threads (at least one)."""
        return max(1, self.threads)

    @property
    def capacity(self) -> int:
        """Credits announced to the broker: jobs computed at once plus the prefetched ones."""
        return self.compute_threads + max(0, self.prefetch)

    @property
    def frame_limit_bytes(self) -> int:
        """``ZMQ_MAXMSGSIZE`` of the broker socket [bytes]."""
        return self.max_frame_bytes or self.max_message_bytes + MAX_HEADER_BYTES

    @property
    def expiry_s(self) -> float:
        """Silence after which the broker is declared dead [s]."""
        return self.heartbeat_s * self.liveness


class Phase(enum.StrEnum):
    """Where the worker is in its life."""

    NEW = "new"  # before Start
    CONNECTED = "connected"  # registered (or registering) with a broker it hears
    BACKOFF = "backoff"  # the broker went silent: waiting to reconnect
    DRAINING = "draining"  # stop requested: finishing running jobs
    STOPPED = "stopped"  # the final Disconnect was sent


@dataclass
class WorkerState:
    """All the worker's protocol state; ``stats`` counts events worth monitoring.

    ``outstanding`` counts, per job id, the jobs handed to the compute threads (or run inline)
    whose answer or drop was not reported yet (a counter: a broker may send one id twice).
    """

    config: WorkerConfig
    name: str
    kinds: tuple[str, ...]
    host: str = ""
    pid: int = 0
    phase: Phase = Phase.NEW
    connections: int = 0  # sockets opened: the identity of the current one is name/connections
    #: jobs enqueued under an older generation are dropped unstarted; it changes only with a
    #: :class:`TakeQueued` (which tells the shell), i.e. whenever the queued jobs are given up
    generation: int = 0
    outstanding: Counter = field(default_factory=Counter)
    last_recv: float = 0.0  # last message from the broker [s]
    last_send: float = 0.0  # last message to the broker [s]
    last_touch: float = float("-inf")  # last health-file refresh [s]
    backoff_s: float = 0.0  # wait before the next reconnection [s]
    reconnect_at: float = 0.0  # when BACKOFF ends [s]
    draining_since: float = 0.0  # when the stop was requested [s]
    answered_since_tick: bool = False  # results went out since the last Tick
    sent_since_tick: bool = False  # anything went out since the last Tick
    check_due: bool = False  # results went out last turn: a heartbeat follows now
    #: answers finished while in BACKOFF, sent after the next Ready: (job id, payload)
    held: list = field(default_factory=list)
    stats: Counter = field(default_factory=Counter)

    def ready(self) -> Ready:
        """The registration message."""
        cfg = self.config
        return Ready(
            worker=self.name,
            capacity=cfg.capacity,
            threads=cfg.compute_threads,
            kinds=list(self.kinds),
            host=self.host,
            pid=self.pid,
        )


# --- events ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Start:
    """The loop starts: connect and register."""

    now: float


@dataclass(frozen=True, slots=True)
class Received:
    """One decoded message from the broker."""

    now: float
    message: Message


@dataclass(frozen=True, slots=True)
class Malformed:
    """A message from the broker the wire decoder rejected (``oversized``: over the size limit,
    its frames dropped). ``code`` and ``request_id`` come from the ``ProtocolError``."""

    now: float
    code: str
    text: str
    request_id: str = ""
    oversized: bool = False


@dataclass(frozen=True, slots=True)
class Answered:
    """Answers of jobs, ready to go to the broker: ``(job id, payload)`` with payload the encoded
    frames (from a compute thread's pipe) or a message (a ``Result`` or ``Failure``)."""

    now: float
    answers: tuple[tuple[str, Any], ...]


@dataclass(frozen=True, slots=True)
class Dropped:
    """Jobs a compute thread dropped unstarted (cancelled, or queued for an older generation)."""

    now: float
    jobs: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class QueuedTaken:
    """The reply to :class:`TakeQueued`: the unstarted jobs the shell removed from its queue."""

    now: float
    jobs: tuple[str, ...]
    purpose: str


@dataclass(frozen=True, slots=True)
class StopRequested:
    """SIGTERM, SIGINT or :meth:`Worker.request_stop`."""

    now: float


@dataclass(frozen=True, slots=True)
class Tick:
    """A turn of the loop (after a poll returned): timers are checked."""

    now: float


Event = Start | Received | Malformed | Answered | Dropped | QueuedTaken | StopRequested | Tick


# --- actions --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Connect:
    """Close the broker socket (if any) and open a new one with this identity."""

    identity: str


@dataclass(frozen=True, slots=True)
class Send:
    """Encode a message and queue it for the broker."""

    message: Message


@dataclass(frozen=True, slots=True)
class SendFrames:
    """Queue already encoded frames (a result from a compute thread) for the broker."""

    frames: list


@dataclass(frozen=True, slots=True)
class Enqueue:
    """Queue a job for the compute threads (dropped unstarted if ``generation`` is old by then)."""

    job: Job
    generation: int


@dataclass(frozen=True, slots=True)
class RunInline:
    """Run an instant job in the socket thread; the shell reports its answer as :class:`Answered`."""

    job: Job


@dataclass(frozen=True, slots=True)
class CancelJobs:
    """Drop these jobs if not started yet, stop them if running."""

    jobs: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class AbortAll:
    """Stop every running job (at its DEM loop's next batch of steps)."""


@dataclass(frozen=True, slots=True)
class TakeQueued:
    """Set the shell's job generation, take the unstarted jobs off the queue and report them
    (:class:`QueuedTaken` with this ``purpose``: ``"stop"``, ``"reconnect"``, ``"re-register"``)."""

    purpose: str
    generation: int


@dataclass(frozen=True, slots=True)
class TouchHealth:
    """Refresh the health file's mtime."""


@dataclass(frozen=True, slots=True)
class Log:
    """A log line; ``peer``: rate-limited per peer (:class:`~femdem_protocol.peer_log.PeerLog`)."""

    level: int
    text: str
    peer: str = ""


@dataclass(frozen=True, slots=True)
class Exit:
    """Flush what is queued and end the loop."""


Action = (
    Connect | Send | SendFrames | Enqueue | RunInline | CancelJobs | AbortAll | TakeQueued | TouchHealth | Log | Exit
)


# --- the machine ----------------------------------------------------------------------------------


def is_instant(job: Job) -> bool:
    """A ``noop`` job without sleep and store I/O (broker benchmarks) runs inline in the socket
    thread: handing it to a compute thread would only measure the thread switch."""
    return job.kind == "noop" and not job.params.get("sleep_s") and job.snapshot_key is None and job.trial_key is None


def _send(state: WorkerState, now: float, actions: list, message: Message) -> None:
    actions.append(Send(message))
    state.last_send = now
    state.sent_since_tick = True


def _connect(state: WorkerState, now: float, actions: list) -> None:
    state.connections += 1
    state.phase = Phase.CONNECTED
    state.last_recv = now
    actions.append(Connect(f"{state.name}/{state.connections}"))
    _send(state, now, actions, state.ready())
    held, state.held = state.held, []
    _send_answers(state, now, actions, held)


def _send_answers(state: WorkerState, now: float, actions: list, answers) -> None:
    for job_id, payload in answers:
        _forget(state, (job_id,))
        actions.append(SendFrames(payload) if isinstance(payload, list) else Send(payload))
    if answers:
        state.last_send = now
        state.sent_since_tick = state.answered_since_tick = True


def _forget(state: WorkerState, jobs) -> None:
    """The jobs are no longer outstanding (answered, dropped or taken off the queue)."""
    for job_id in jobs:
        n = state.outstanding[job_id]
        if n > 1:
            state.outstanding[job_id] = n - 1
        else:
            state.outstanding.pop(job_id, None)


def _on_job(state: WorkerState, ev: Received, job: Job, actions: list) -> None:
    if state.phase is Phase.DRAINING:
        _send(state, ev.now, actions, Disconnect(reason="worker stopping", handback=[job.id], final=False))
    elif job.kind not in state.kinds:
        state.stats["unknown_kind"] += 1
        _send(
            state,
            ev.now,
            actions,
            Failure(
                id=job.id,
                code="unknown_kind",
                attempt=job.attempt,
                worker=state.name,
                error=f"job kind {job.kind!r} is not registered on worker {state.name} (known: {list(state.kinds)})",
            ),
        )
    else:
        state.outstanding[job.id] += 1
        actions.append(RunInline(job) if is_instant(job) else Enqueue(job, state.generation))


def _on_received(state: WorkerState, ev: Received, actions: list) -> None:
    if state.phase is Phase.BACKOFF:  # the old connection: the reconnection is decided
        state.stats["ignored_in_backoff"] += 1
        return
    state.last_recv = ev.now
    state.backoff_s = state.config.heartbeat_s
    msg = ev.message
    if isinstance(msg, Job):
        _on_job(state, ev, msg, actions)
    elif isinstance(msg, Cancel):
        jobs = tuple(j for j in msg.jobs if j in state.outstanding)
        if jobs:
            actions.append(CancelJobs(jobs))
    elif isinstance(msg, Disconnect):
        actions.append(Log(logging.INFO, f"broker asks to re-register: {msg.reason}"))
        state.generation += 1
        actions.append(TakeQueued("re-register", state.generation))
        _send(state, ev.now, actions, state.ready())
    elif isinstance(msg, Heartbeat):
        pass
    elif isinstance(msg, Error):
        actions.append(Log(logging.WARNING, f"broker reports error {msg.code}: {msg.message}"))
    else:
        _send(
            state,
            ev.now,
            actions,
            Error(id=msg.id, code="unexpected", message=f"op {msg.op!r} is not accepted by a worker"),
        )


def _on_malformed(state: WorkerState, ev: Malformed, actions: list) -> None:
    if state.phase is Phase.BACKOFF:
        state.stats["ignored_in_backoff"] += 1
        return
    state.last_recv = ev.now
    state.backoff_s = state.config.heartbeat_s
    if ev.oversized:
        state.stats["oversized_dropped"] += 1
    state.stats["rejected_messages"] += 1
    actions.append(Log(logging.WARNING, f"rejected message from the broker: {ev.text}", peer="broker"))
    _send(state, ev.now, actions, Error(id=ev.request_id, code=ev.code, message=ev.text[:1000]))


def _on_queued_taken(state: WorkerState, ev: QueuedTaken, actions: list) -> None:
    _forget(state, ev.jobs)
    if ev.purpose == "stop":
        _send(state, ev.now, actions, Disconnect(reason="worker stopping", handback=list(ev.jobs), final=False))


def _on_stop(state: WorkerState, ev: StopRequested, actions: list) -> None:
    if state.phase in (Phase.DRAINING, Phase.STOPPED):
        return
    if state.phase is Phase.BACKOFF:  # no broker to wait for: reconnect now, then drain
        _connect(state, ev.now, actions)
    state.phase = Phase.DRAINING
    state.draining_since = ev.now
    actions.append(TakeQueued("stop", state.generation))


def _check_after_results(state: WorkerState, now: float, actions: list) -> None:
    """The heartbeat a turn after results went out (the broker holds results until it hears from
    their worker again, ``hold_results``: any message a turn after them is that word)."""
    if state.answered_since_tick:
        state.check_due = True
    elif state.check_due:
        state.check_due = False
        if not state.sent_since_tick and state.phase is not Phase.BACKOFF:
            _send(state, now, actions, Heartbeat())
    state.answered_since_tick = state.sent_since_tick = False


def _drained(state: WorkerState, now: float, actions: list) -> bool:
    """While draining: the final Disconnect once nothing is outstanding or the grace is over."""
    grace_s = state.config.grace_s
    idle = not state.outstanding
    if not idle and now - state.draining_since <= grace_s:
        return False
    running = sorted(state.outstanding)
    if not idle:
        actions.append(AbortAll())  # their DEM loops stop at the next batch of steps
        actions.append(Log(logging.WARNING, f"grace {grace_s:.1f} s over: handing back {running}"))
    _send(state, now, actions, Disconnect(reason="worker stopped", handback=running, final=True))
    state.phase = Phase.STOPPED
    actions.append(Exit())
    return True


def _lose_broker(state: WorkerState, now: float, actions: list) -> None:
    """The broker is silent past its expiry: give up the queue and back off before reconnecting."""
    cfg = state.config
    actions.append(
        Log(
            logging.WARNING,
            f"broker {cfg.broker} silent for {now - state.last_recv:.1f} s: reconnecting in {state.backoff_s:.1f} s",
        )
    )
    state.stats["reconnects"] += 1
    state.generation += 1
    actions.append(TakeQueued("reconnect", state.generation))
    state.phase = Phase.BACKOFF
    state.reconnect_at = now + state.backoff_s
    state.backoff_s = min(2 * state.backoff_s, cfg.reconnect_max_s)


def _on_tick(state: WorkerState, ev: Tick, actions: list) -> None:
    now, cfg = ev.now, state.config
    if state.phase is Phase.NEW:
        return
    _check_after_results(state, now, actions)
    if state.phase is Phase.DRAINING and _drained(state, now, actions):
        return
    if state.phase is Phase.BACKOFF:
        if now >= state.reconnect_at:
            _connect(state, now, actions)
    elif now - state.last_send >= cfg.heartbeat_s:
        _send(state, now, actions, Heartbeat())
    if cfg.health_file is not None and now - state.last_touch >= cfg.heartbeat_s:
        state.last_touch = now
        actions.append(TouchHealth())
    if state.phase is Phase.CONNECTED and now - state.last_recv > cfg.expiry_s:
        _lose_broker(state, now, actions)


def _on_answered(state: WorkerState, ev: Answered, actions: list) -> None:
    if state.phase is Phase.BACKOFF:
        state.held.extend(ev.answers)
    else:
        _send_answers(state, ev.now, actions, ev.answers)


def _on_dropped(state: WorkerState, ev: Dropped, actions: list) -> None:
    _forget(state, ev.jobs)


def _on_start(state: WorkerState, ev: Start, actions: list) -> None:
    if state.phase is not Phase.NEW:
        return
    state.backoff_s = state.config.heartbeat_s
    if state.config.health_file is not None:
        state.last_touch = ev.now
        actions.append(TouchHealth())
    _connect(state, ev.now, actions)


#: the transition of each event type
_TRANSITIONS: dict[type, Callable[[WorkerState, Any, list], None]] = {
    Answered: _on_answered,
    Received: _on_received,
    Tick: _on_tick,
    Dropped: _on_dropped,
    Malformed: _on_malformed,
    QueuedTaken: _on_queued_taken,
    StopRequested: _on_stop,
    Start: _on_start,
}


def handle(state: WorkerState, event: Event) -> tuple[WorkerState, list[Action]]:
    """Apply ``event`` to ``state`` (in place); return the state and the actions to execute, in order.

    Raises only on a programming error (an event type it does not know); nothing in a broker's
    message makes it raise. After the final Disconnect (``Phase.STOPPED``) every event is ignored.
    """
    transition = _TRANSITIONS.get(type(event))
    if transition is None:
        raise TypeError(f"not a worker event: {event!r}")
    actions: list[Action] = []
    if state.phase is not Phase.STOPPED:
        transition(state, event, actions)
    return state, actions


def poll_timeout_s(state: WorkerState, now: float, turn_s: float) -> float:
    """How long the loop may wait for a message before its next :class:`Tick` [s].

    ``turn_s``: the loop's turn while jobs are outstanding (a third of the last job, at most
    ``result_delay_s``; see :class:`WorkerConfig`).
    """
    cfg = state.config
    timeout = cfg.heartbeat_s / 2
    if cfg.result_delay_s > 0 and state.outstanding:
        timeout = min(timeout, turn_s)
    if state.check_due or state.answered_since_tick:  # say soon that this process lives on
        timeout = min(timeout, CHECK_AFTER_RESULTS_S)
    if state.phase is Phase.BACKOFF:
        timeout = min(timeout, max(0.0, state.reconnect_at - now))
    return timeout
