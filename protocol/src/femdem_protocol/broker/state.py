"""The broker's logic as a pure state machine: ``handle(state, event) -> (state, actions)``.

No sockets, no clock: every event carries ``now`` [s] and every effect is returned as an action, so
the logic is unit-tested without a network (the pattern of dask's ``worker_state_machine``). The
socket loop in :mod:`femdem_protocol.broker.loop` turns messages into events and executes actions.
Job payloads are opaque frames here; the loop decodes and validates them.

Reliability rules (after the ZeroMQ guide's Paranoid Pirate / Majordomo patterns):

* credit-based flow control: a worker announces ``capacity`` (jobs in flight) and ``threads``
  (computed at once, in arrival order); jobs go round-robin to workers with free credit;
* a worker silent for ``heartbeat_s * liveness`` is dead: its jobs are re-dispatched. The oldest
  ``threads`` of its jobs were running and count as a *loss*; the prefetched rest go back unpenalised;
* a job attempt longer than its ``timeout_s`` counts as a loss and is re-dispatched (the worker is
  told to cancel it);
* a job lost ``max_attempts`` times is failed (``poison`` / ``timeout``) instead of killing workers
  forever;
* every job that was on a worker when it died (or that timed out) becomes a *suspect* and is
  re-run alone on an otherwise idle worker, so that the next death is blamed on the right job even
  if the dead worker's last results never left it (a poison job prefetched behind an innocent one
  costs at most one extra worker);
* a result is accepted only from the worker the job is currently assigned to, for the current
  attempt: a late answer from a worker declared dead is dropped (``duplicates_dropped``);
* a worker's ``Disconnect`` hands jobs back: they are re-dispatched at once, unpenalised;
* a client silent for ``client_timeout_s`` (it pings while it waits in ``map``) is gone: its
  outstanding jobs are cancelled so that they do not occupy the workers;
* a worker's advertised ``capacity`` is clamped to ``max_capacity`` (and ``threads`` to its
  capacity): a peer announcing ``capacity=100000`` gets no more jobs than a configured worker may hold
  (``capacity_clamped``);
* lease: a worker that holds jobs and answers none of them (no result, failure or rejection) for
  longer than the longest ``timeout_s`` of the jobs it holds (it only heartbeats) loses the lease:
  it is removed and told to register again (a real worker does at once), its oldest ``threads``
  jobs count as lost (as timed out: re-run alone) and the rest go back unpenalised
  (``leases_expired``). A hoarder therefore keeps no job longer than one timeout, and a job is
  no longer stuck behind a hung job on the same worker;
* a result is trusted only once its worker was seen alive after it (``hold_results``, on by
  default): it is held until the worker's next message (its next result, or the heartbeat a worker
  sends right after its results, ~1 ms later), then forwarded. A worker that dies meanwhile (silent,
  or unreachable: killed by a signal, e.g. SIGABRT of a corrupted heap) may have sent it from a
  damaged process, so its held results are dropped and their jobs re-run alone as suspects
  (``results_distrusted``); its running jobs count a loss toward ``max_attempts`` (the poison cap),
  as for any death.
"""

from __future__ import annotations

from collections import Counter, OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from femdem_protocol.messages import Cancel, Disconnect, Failure, Heartbeat, Message
from femdem_protocol.status import JobStatus

__all__ = [
    "BrokerConfig",
    "LATENCY_BUCKETS_S",
    "JobRecord",
    "WorkerRecord",
    "BrokerState",
    "ClientSubmit",
    "ClientCancel",
    "ClientSeen",
    "WorkerReady",
    "WorkerSeen",
    "WorkerResult",
    "WorkerRejected",
    "WorkerDisconnect",
    "PeerUnreachable",
    "Tick",
    "Event",
    "SendJob",
    "SendToClient",
    "SendToWorker",
    "Action",
    "handle",
]


#: upper bounds of the job-latency histogram [s]
LATENCY_BUCKETS_S = (0.001, 0.01, 0.1, 0.5, 1.0, 5.0, 30.0, 120.0, 600.0)


def _record_latency(state: BrokerState, seconds: float) -> None:
    lat = state.latency
    lat["count"] += 1
    lat["sum"] += seconds
    for le in lat["buckets"]:
        if seconds <= le:
            lat["buckets"][le] += 1


@dataclass(frozen=True)
class BrokerConfig:
    """Broker tuning. ``heartbeat_s`` [s]; a peer is dead after ``liveness`` silent intervals."""

    heartbeat_s: float = 1.0
    liveness: int = 3
    max_attempts: int = 3
    client_timeout_s: float = 30.0
    #: most jobs in flight on one worker, whatever its Ready says (threads + prefetch of a big host)
    max_capacity: int = 64
    #: hold each result until its worker is seen alive after it (see the module docstring)
    hold_results: bool = True

    @property
    def expiry_s(self) -> float:
        """Silence after which a worker is declared dead [s]."""
        return self.heartbeat_s * self.liveness


@dataclass
class JobRecord:
    """A job known to the broker (queued or in flight)."""

    job_id: str
    client: bytes
    frames: list[Any]
    run: str = ""
    timeout_s: float = 60.0
    attempt: int = -1  # index of the current dispatch (-1: never dispatched)
    losses: int = 0  # attempts lost to a dead worker, a timeout or a retryable failure
    suspect: bool = False  # was on a dying worker / timed out: runs alone from now on
    status: JobStatus = JobStatus.QUEUED
    worker: bytes | None = None
    deadline: float = float("inf")
    submitted: float = 0.0  # when the client submitted it [s, monotonic]


@dataclass
class WorkerRecord:
    """A registered worker: ``inflight`` keeps the dispatch order (oldest first)."""

    wid: bytes
    name: str = ""
    capacity: int = 1
    threads: int = 1
    inflight: OrderedDict[str, None] = field(default_factory=OrderedDict)
    expires: float = 0.0
    last_sent: float = 0.0
    draining: bool = False
    congested: bool = False  # its send queue was full; cleared by its next message
    exclusive: bool = False  # runs a suspect job alone
    queued_for_dispatch: bool = False
    progress: float = 0.0  # last answer (result, failure, rejection) or first job since idle [s]
    #: results received but not yet trusted: (job id, frames, time received [s]), oldest first
    held: list = field(default_factory=list)

    @property
    def free(self) -> int:
        """Free credits."""
        if self.draining or self.congested or self.exclusive:
            return 0
        return self.capacity - len(self.inflight)


@dataclass
class BrokerState:
    """All broker state; ``stats`` counts events worth monitoring."""

    config: BrokerConfig = field(default_factory=BrokerConfig)
    jobs: dict[str, JobRecord] = field(default_factory=dict)
    pending: deque = field(default_factory=deque)
    suspects: deque = field(default_factory=deque)
    workers: dict[bytes, WorkerRecord] = field(default_factory=dict)
    available: deque = field(default_factory=deque)
    clients: dict[bytes, float] = field(default_factory=dict)  # client -> last heard [s]
    stats: Counter = field(default_factory=Counter)
    #: submit-to-result time of finished jobs: count, sum [s] and cumulative counts per bucket
    #: upper bound ``le`` [s] (Prometheus histogram convention)
    latency: dict = field(
        default_factory=lambda: {"count": 0, "sum": 0.0, "buckets": {le: 0 for le in LATENCY_BUCKETS_S}}
    )


# --- events ---------------------------------------------------------------------------------------


@dataclass(slots=True)
class ClientSubmit:
    now: float
    client: bytes
    job_id: str
    frames: list[Any]
    run: str = ""
    timeout_s: float = 60.0


@dataclass(slots=True)
class ClientCancel:
    now: float
    client: bytes
    run: str = ""
    jobs: tuple[str, ...] = ()


@dataclass(slots=True)
class ClientSeen:
    """A ping (or any other message) from a client: it is alive."""

    now: float
    client: bytes


@dataclass(slots=True)
class WorkerReady:
    now: float
    wid: bytes
    name: str = ""
    capacity: int = 1
    threads: int = 1


@dataclass(slots=True)
class WorkerSeen:
    """Any other message (heartbeat, error) from a worker: it is alive."""

    now: float
    wid: bytes


@dataclass(slots=True)
class WorkerResult:
    """A Result (``ok``) or Failure from a worker; ``frames`` are forwarded to the client."""

    now: float
    wid: bytes
    job_id: str
    attempt: int
    frames: list[Any]
    ok: bool = True
    retryable: bool = False
    error: str = ""


@dataclass(slots=True)
class WorkerRejected:
    """A worker answered with an ``Error`` (``code``, ``message``): it could not accept the message
    ``job_id`` (e.g. a field of a job is malformed). A job it holds fails with that reason, without
    a retry: a message malformed for one worker is malformed for all."""

    now: float
    wid: bytes
    job_id: str
    code: str
    message: str


@dataclass(slots=True)
class WorkerDisconnect:
    now: float
    wid: bytes
    handback: tuple[str, ...] = ()
    final: bool = True


@dataclass(slots=True)
class PeerUnreachable:
    """A send to ``peer`` failed: ``gone`` (EHOSTUNREACH: disconnected) or its queue is full;
    ``job_id`` if it was a job dispatch."""

    now: float
    peer: bytes
    is_worker: bool
    job_id: str | None = None
    gone: bool = True


@dataclass(slots=True)
class Tick:
    now: float


Event = (
    ClientSubmit
    | ClientCancel
    | ClientSeen
    | WorkerReady
    | WorkerSeen
    | WorkerResult
    | WorkerRejected
    | WorkerDisconnect
    | PeerUnreachable
    | Tick
)


# --- actions --------------------------------------------------------------------------------------


@dataclass(slots=True)
class SendJob:
    """Dispatch the job's frames to a worker, with the header's ``attempt`` set to ``attempt``."""

    wid: bytes
    job_id: str
    attempt: int
    frames: list[Any]


@dataclass(slots=True)
class SendToClient:
    """Send ``frames`` (already encoded) or ``message`` to a client."""

    client: bytes
    frames: list[Any] | None = None
    message: Message | None = None


@dataclass(slots=True)
class SendToWorker:
    wid: bytes
    message: Message


Action = SendJob | SendToClient | SendToWorker


# --- transitions ----------------------------------------------------------------------------------


def handle(state: BrokerState, event: Event) -> tuple[BrokerState, list[Action]]:
    """Apply ``event`` to ``state`` (updated in place and returned) and return the actions."""
    actions: list[Action] = []
    _HANDLERS[type(event)](state, event, actions)
    _dispatch(state, event.now, actions)
    return state, actions


def _make_available(state: BrokerState, w: WorkerRecord) -> None:
    if w.free > 0 and not w.queued_for_dispatch:
        w.queued_for_dispatch = True
        state.available.append(w.wid)


def _release(state: BrokerState, job: JobRecord) -> None:
    """Take ``job`` off its worker and give the worker its credit back."""
    if job.worker is not None:
        w = state.workers.get(job.worker)
        if w is not None:
            w.inflight.pop(job.job_id, None)
            if not w.inflight:
                w.exclusive = False
            _make_available(state, w)
        job.worker = None


def _finish(state: BrokerState, job: JobRecord, status: JobStatus) -> None:
    """Remove a job from the broker (done, failed or cancelled) and free its worker credit."""
    job.status = status
    state.jobs.pop(job.job_id, None)
    _release(state, job)


def _fail(
    state: BrokerState,
    job: JobRecord,
    code: str,
    error: str,
    actions: list[Action],
    status: JobStatus = JobStatus.FAILED,
) -> None:
    _finish(state, job, status)
    state.stats[f"failed_{code}"] += 1
    actions.append(
        SendToClient(
            job.client,
            message=Failure(id=job.job_id, code=code, error=error, retryable=False, attempts=job.attempt + 1),
        )
    )


def _requeue(
    state: BrokerState, job: JobRecord, *, lost: bool, code: str, why: str, actions: list[Action], suspect: bool = False
) -> None:
    """Take ``job`` off its worker and queue it again (front; suspects to their own queue); fail
    it after max_attempts losses."""
    _release(state, job)
    job.suspect = job.suspect or suspect
    if lost:
        job.losses += 1
        if job.losses >= state.config.max_attempts:
            _fail(
                state,
                job,
                code,
                f"job {job.job_id} lost {job.losses} times (last: {why}); "
                f"giving up after max_attempts={state.config.max_attempts}",
                actions,
            )
            return
    job.status = JobStatus.QUEUED
    job.deadline = float("inf")
    if job.suspect:
        state.suspects.append(job.job_id)
    else:
        state.pending.appendleft(job.job_id)
    state.stats["redispatched"] += 1


def _assign(state: BrokerState, w: WorkerRecord, job: JobRecord, now: float, actions: list[Action]) -> None:
    job.attempt += 1
    job.status = JobStatus.RUNNING
    job.worker = w.wid
    job.deadline = now + job.timeout_s
    if not w.inflight:
        w.progress = now  # the lease starts with its first job
    w.inflight[job.job_id] = None
    w.last_sent = now
    actions.append(SendJob(w.wid, job.job_id, job.attempt, job.frames))
    state.stats["dispatched"] += 1


def _dispatch_suspects(state: BrokerState, now: float, actions: list[Action]) -> None:
    """Each suspect job goes alone to an idle worker, which gets nothing else meanwhile."""
    while state.suspects:
        job = state.jobs.get(state.suspects[0])
        if job is None or job.status is not JobStatus.QUEUED:
            state.suspects.popleft()
            continue
        idle = next(
            (w for w in state.workers.values() if not w.inflight and not (w.draining or w.congested or w.exclusive)),
            None,
        )
        if idle is None:
            return
        state.suspects.popleft()
        _assign(state, idle, job, now, actions)
        idle.exclusive = True
        state.stats["dispatched_alone"] += 1


def _dispatch(state: BrokerState, now: float, actions: list[Action]) -> None:
    if state.suspects:
        _dispatch_suspects(state, now, actions)
    while state.pending and state.available:
        wid = state.available.popleft()
        w = state.workers.get(wid)
        if w is None:
            continue
        w.queued_for_dispatch = False
        if w.free <= 0:
            continue
        job = None
        while state.pending:
            candidate = state.jobs.get(state.pending.popleft())
            if candidate is not None and candidate.status is JobStatus.QUEUED:
                job = candidate
                break
        if job is None:
            _make_available(state, w)
            break
        _assign(state, w, job, now, actions)
        _make_available(state, w)


def _on_submit(state: BrokerState, ev: ClientSubmit, actions: list[Action]) -> None:
    from femdem_protocol.messages import Error

    state.clients[ev.client] = ev.now
    if ev.job_id in state.jobs:
        actions.append(
            SendToClient(
                ev.client,
                message=Error(id=ev.job_id, code="duplicate", message=f"job id {ev.job_id!r} is already queued"),
            )
        )
        return
    state.jobs[ev.job_id] = JobRecord(
        ev.job_id, ev.client, ev.frames, run=ev.run, timeout_s=ev.timeout_s, submitted=ev.now
    )
    state.pending.append(ev.job_id)
    state.stats["submitted"] += 1


def _on_client_seen(state: BrokerState, ev: ClientSeen, actions: list[Action]) -> None:
    if ev.client in state.clients:
        state.clients[ev.client] = ev.now


def _on_cancel(state: BrokerState, ev: ClientCancel, actions: list[Action]) -> None:
    wanted = set(ev.jobs)
    doomed = [j for j in state.jobs.values() if j.job_id in wanted or (ev.run and j.run == ev.run)]
    _cancel_jobs(state, doomed, actions)


def _cancel_jobs(state: BrokerState, doomed: list[JobRecord], actions: list[Action]) -> None:
    per_worker: dict[bytes, list[str]] = {}
    for job in doomed:
        if job.worker is not None:
            per_worker.setdefault(job.worker, []).append(job.job_id)
        _fail(state, job, "cancelled", f"job {job.job_id} cancelled", actions, JobStatus.CANCELLED)
    for wid, ids in per_worker.items():
        actions.append(SendToWorker(wid, Cancel(jobs=ids)))


def _on_ready(state: BrokerState, ev: WorkerReady, actions: list[Action]) -> None:
    old = state.workers.get(ev.wid)
    if old is not None:  # re-registration: the worker dropped whatever it had
        _lose_worker(state, old, "worker re-registered", actions, penalise=False)
    capacity = min(max(1, ev.capacity), state.config.max_capacity)
    if capacity != ev.capacity:
        state.stats["capacity_clamped"] += 1
    w = WorkerRecord(
        ev.wid,
        ev.name,
        capacity=capacity,
        threads=min(max(1, ev.threads), capacity),
        expires=ev.now + state.config.expiry_s,
        last_sent=ev.now,
    )
    state.workers[ev.wid] = w
    state.stats["workers_registered"] += 1
    _make_available(state, w)


def _touch(state: BrokerState, wid: bytes, now: float, actions: list[Action]) -> WorkerRecord | None:
    w = state.workers.get(wid)
    if w is None:
        state.stats["unknown_worker_messages"] += 1
        actions.append(SendToWorker(wid, Disconnect(reason="unknown worker: register again", final=True)))
        return None
    w.expires = now + state.config.expiry_s
    if w.held:  # the worker is alive after its held results: they are trusted now
        _release_held(state, w, actions)
    if w.congested:
        w.congested = False
        _make_available(state, w)
    return w


def _release_held(state: BrokerState, w: WorkerRecord, actions: list[Action]) -> None:
    """Forward the held results of ``w`` to their clients (the jobs are done)."""
    held, w.held = w.held, []
    for job_id, frames, t in held:
        job = state.jobs.get(job_id)
        if job is None or job.worker != w.wid:
            continue  # cancelled (or re-run) meanwhile
        _finish(state, job, JobStatus.DONE)
        state.stats["done"] += 1
        _record_latency(state, max(0.0, t - job.submitted))
        actions.append(SendToClient(job.client, frames=frames))


def _hold(state: BrokerState, w: WorkerRecord, job: JobRecord, frames: list[Any], now: float) -> None:
    """Keep a result until ``w`` is seen alive again; its credit is free at once."""
    w.held.append((job.job_id, frames, now))
    w.inflight.pop(job.job_id, None)
    if not w.inflight:
        w.exclusive = False
    _make_available(state, w)


def _on_seen(state: BrokerState, ev: WorkerSeen, actions: list[Action]) -> None:
    _touch(state, ev.wid, ev.now, actions)


def _on_result(state: BrokerState, ev: WorkerResult, actions: list[Action]) -> None:
    w = _touch(state, ev.wid, ev.now, actions)
    job = state.jobs.get(ev.job_id)
    if w is None or job is None or job.worker != ev.wid or job.attempt != ev.attempt:
        state.stats["duplicates_dropped"] += 1
        return
    w.progress = ev.now
    if ev.ok and state.config.hold_results:
        if job.job_id not in w.inflight:  # already held: a second copy
            state.stats["duplicates_dropped"] += 1
            return
        _hold(state, w, job, ev.frames, ev.now)
    elif ev.ok:
        _finish(state, job, JobStatus.DONE)
        state.stats["done"] += 1
        _record_latency(state, max(0.0, ev.now - job.submitted))
        actions.append(SendToClient(job.client, frames=ev.frames))
    elif ev.retryable:
        _requeue(state, job, lost=True, code="error", why=ev.error or "retryable failure", actions=actions)
    else:
        _finish(state, job, JobStatus.FAILED)
        state.stats["failed_error"] += 1
        actions.append(SendToClient(job.client, frames=ev.frames))


def _on_rejected(state: BrokerState, ev: WorkerRejected, actions: list[Action]) -> None:
    w = _touch(state, ev.wid, ev.now, actions)
    job = state.jobs.get(ev.job_id) if ev.job_id else None
    if w is None or job is None or job.worker != ev.wid:
        return  # an error about something else (a heartbeat it could not read, ...): it is alive
    w.progress = ev.now
    _fail(state, job, ev.code, f"worker {w.name or ev.wid!r} rejected job {job.job_id}: {ev.message}", actions)


def _lose_worker(state: BrokerState, w: WorkerRecord, why: str, actions: list[Action], *, penalise: bool) -> None:
    """Remove worker ``w``; its oldest ``threads`` jobs were running (lost), the rest prefetched.
    Its held results: forwarded when it leaves alive (``penalise=False``), else dropped and their
    jobs re-run alone (suspects, no loss: the running job is the likelier culprit)."""
    if w.held and not penalise:
        _release_held(state, w, actions)
    elif w.held:
        state.stats["results_distrusted"] += len(w.held)
        for job_id, _, _ in w.held:
            job = state.jobs.get(job_id)
            if job is not None and job.worker == w.wid:
                _requeue(
                    state,
                    job,
                    lost=False,
                    code="poison",
                    why=f"{why} ({w.name}) after its result",
                    actions=actions,
                    suspect=True,
                )
        w.held = []
    state.workers.pop(w.wid, None)
    ids = list(w.inflight)
    running = set(ids[: w.threads]) if penalise else set()
    # suspects queue in order (append); unpenalised jobs go back to the front of pending
    # (appendleft), in reverse so that they keep their order
    for job_id in ids if penalise else reversed(ids):
        job = state.jobs.get(job_id)
        if job is not None:
            _requeue(
                state,
                job,
                lost=job_id in running,
                code="poison",
                why=f"{why} ({w.name})",
                actions=actions,
                suspect=penalise,
            )
    w.inflight.clear()


def _expire_lease(state: BrokerState, w: WorkerRecord, now: float, lease: float, actions: list[Action]) -> None:
    """``w`` held jobs without answering any for longer than ``lease`` [s]: take them away (its
    oldest ``threads`` count as lost, the rest go back unpenalised) and make it register again."""
    state.stats["leases_expired"] += 1
    held = list(w.inflight)
    actions.append(SendToWorker(w.wid, Cancel(jobs=held)))
    actions.append(
        SendToWorker(
            w.wid,
            Disconnect(
                reason=f"lease expired: {len(held)} jobs held without an answer for {now - w.progress:.1f} s "
                f"(> timeout_s {lease:g}); register again",
                final=True,
            ),
        )
    )
    state.workers.pop(w.wid, None)
    running = set(held[: w.threads])
    for job_id in reversed(held):  # appendleft in reverse: the jobs keep their order
        job = state.jobs.get(job_id)
        if job is not None:
            lost = job_id in running  # as a timed-out attempt: counted, and re-run alone
            state.stats["timeouts"] += lost
            _requeue(
                state,
                job,
                lost=lost,
                code="timeout",
                suspect=lost,
                actions=actions,
                why=f"attempt exceeded timeout_s={job.timeout_s} (lease of {w.name or w.wid!r} expired)",
            )
    w.inflight.clear()


def _on_disconnect(state: BrokerState, ev: WorkerDisconnect, actions: list[Action]) -> None:
    w = state.workers.get(ev.wid)
    if w is None:
        return
    w.expires = ev.now + state.config.expiry_s
    if w.held:  # it is alive and says goodbye: its results are trusted
        _release_held(state, w, actions)
    for job_id in ev.handback:
        job = state.jobs.get(job_id)
        if job is not None and job.worker == ev.wid:
            _requeue(state, job, lost=False, code="error", why="handed back", actions=actions)
            state.stats["handed_back"] += 1
    if ev.final:  # a graceful goodbye: anything it still held is re-run without blame
        _lose_worker(state, w, "worker disconnected", actions, penalise=False)
        state.stats["workers_disconnected"] += 1
    else:
        w.draining = True


def _on_unreachable(state: BrokerState, ev: PeerUnreachable, actions: list[Action]) -> None:
    state.stats["send_failures"] += 1
    if not ev.is_worker:
        return  # the client is gone: its results are dropped
    w = state.workers.get(ev.peer)
    if w is None:
        return
    if ev.gone:  # disconnected: as good as dead, its running jobs are lost
        state.stats["workers_lost"] += 1
        _lose_worker(state, w, "worker unreachable", actions, penalise=True)
    elif ev.job_id is not None and ev.job_id in state.jobs:  # queue full: try again later
        w.congested = True
        _requeue(state, state.jobs[ev.job_id], lost=False, code="error", why="send queue full", actions=actions)


def _on_tick(state: BrokerState, ev: Tick, actions: list[Action]) -> None:
    now = ev.now
    gone = {c for c, seen in state.clients.items() if now - seen > state.config.client_timeout_s}
    if gone:
        for c in gone:
            del state.clients[c]
        doomed = [j for j in state.jobs.values() if j.client in gone]
        state.stats["clients_expired"] += len(gone)
        state.stats["cancelled_for_lost_client"] += len(doomed)
        _cancel_jobs(state, doomed, actions)
    for w in [w for w in state.workers.values() if w.expires < now]:
        state.stats["workers_expired"] += 1
        _lose_worker(state, w, "worker missed its heartbeats", actions, penalise=True)
    for w in [w for w in state.workers.values() if w.inflight]:
        lease = max((j.timeout_s for j in (state.jobs.get(i) for i in w.inflight) if j is not None), default=0.0)
        if lease and now - w.progress > lease:
            _expire_lease(state, w, now, lease, actions)
    for w in list(state.workers.values()):
        overdue = [j for j in (state.jobs.get(i) for i in w.inflight) if j is not None and j.deadline < now]
        if overdue:
            actions.append(SendToWorker(w.wid, Cancel(jobs=[j.job_id for j in overdue])))
            w.last_sent = now
        for job in overdue:
            state.stats["timeouts"] += 1
            _requeue(
                state,
                job,
                lost=True,
                code="timeout",
                why=f"attempt exceeded timeout_s={job.timeout_s}",
                actions=actions,
                suspect=True,
            )
        if now - w.last_sent >= state.config.heartbeat_s:
            w.last_sent = now
            actions.append(SendToWorker(w.wid, Heartbeat()))


#: the transition of each event type (its event parameter typed per handler)
_HANDLERS: dict[type, Callable[[BrokerState, Any, list[Action]], None]] = {
    ClientSubmit: _on_submit,
    ClientCancel: _on_cancel,
    ClientSeen: _on_client_seen,
    WorkerReady: _on_ready,
    WorkerSeen: _on_seen,
    WorkerResult: _on_result,
    WorkerRejected: _on_rejected,
    WorkerDisconnect: _on_disconnect,
    PeerUnreachable: _on_unreachable,
    Tick: _on_tick,
}
