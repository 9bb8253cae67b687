"""Driver-side client of the RVE broker: scatter the jobs of one Newton iteration, gather results.

Usage::

    with BrokerClient(broker.frontend_url) as client:
        results = client.map([Job(kind="dem", run=run, gp=g, step=s, snapshot_key=k,
                                  trial_key=t, dF=dF, params=p) for ...])

``map`` returns the :class:`~femdem_protocol.messages.Result` of every job in job order, or raises
:class:`JobsFailed` listing the failed jobs (index, id, code, error). Jobs are pipelined with at most
``window`` unanswered at a time; the broker is pinged while waiting and a silent broker raises
:class:`BrokerUnavailable`. A client is used from one thread; :meth:`cancel` may be called from any
thread (it uses its own socket).

Replies are decoded by the total decoder of :mod:`femdem_protocol.wire`: a malformed reply that
names one of the call's jobs fails that job; any other malformed reply is counted
(``stats["rejected_messages"]``), logged at most once a minute and dropped, never raised. The
socket sets ``ZMQ_MAXMSGSIZE`` and, with ``curve`` keys on a TCP/IPC endpoint, is a CURVE client.
"""

from __future__ import annotations

import dataclasses
import logging
import time
import uuid
from collections.abc import Sequence
from typing import Any, Literal, cast, overload

import zmq

from femdem_protocol import curve as zcurve
from femdem_protocol.messages import Cancel, Error, Failure, Heartbeat, Job, Result
from femdem_protocol.peer_log import PeerLog
from femdem_protocol.wire import (
    MAX_HEADER_BYTES,
    MAX_MESSAGE_BYTES,
    ProtocolError,
    decode,
    decode_many,
    encode,
    encode_many,
)

__all__ = ["BrokerClient", "JobsFailed", "BrokerUnavailable", "MapCancelled"]

log = logging.getLogger(__name__)

_FIRST_BATCH = 4  # jobs in the first message of a map() call
_FIRST_YIELD_S = 2e-4  # pause after it, for a broker thread in this process to dispatch them [s]


_FIELDS: dict[type, tuple[str, ...]] = {}


def _with_id(job: Job, job_id: str) -> Job:
    """``dataclasses.replace(job, id=job_id)`` without the generic machinery (~1 us, not ~9 us:
    the messages are plain frozen dataclasses without ``__post_init__``)."""
    cls = type(job)
    names = _FIELDS.get(cls)
    if names is None:
        names = _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls))
    new = object.__new__(cls)
    for name in names:
        object.__setattr__(new, name, getattr(job, name))
    object.__setattr__(new, "id", job_id)
    return new


class BrokerUnavailable(RuntimeError):
    """The broker did not answer for ``broker_timeout_s``."""


class MapCancelled(RuntimeError):
    """The ``cancel`` event of a :meth:`BrokerClient.map` was set; its open jobs were cancelled."""


class JobsFailed(RuntimeError):
    """Some jobs of a :meth:`BrokerClient.map` failed.

    Attributes
    ----------
    failures : ``{job index: Failure}``
    results : list with the :class:`Result` of each successful job and ``None`` for failed ones
    """

    def __init__(self, failures: dict[int, Failure], results: list[Result | None]) -> None:
        self.failures = failures
        self.results = results
        lines = [f"  job {i} ({f.id}): {f.code}: {f.error}" for i, f in sorted(failures.items())[:20]]
        more = f"\n  ... and {len(failures) - 20} more" if len(failures) > 20 else ""
        super().__init__(f"{len(failures)} of {len(results)} jobs failed:\n" + "\n".join(lines) + more)


class _MapCall:
    """The bookkeeping of one :meth:`BrokerClient.map` call."""

    __slots__ = ("jobs", "ids", "index", "out", "failures", "remaining", "next_send")

    def __init__(self, jobs: Sequence[Job], ids: list[str], index: dict[str, int]) -> None:
        self.jobs = jobs
        self.ids = ids  # the job ids, in job order
        self.index = index  # job id -> job index
        self.out: list[Result | Failure | None] = [None] * len(jobs)  # the answers, in job order
        self.failures: dict[int, Failure] = {}  # job index -> its Failure
        self.remaining = len(jobs)  # jobs unanswered
        self.next_send = 0  # index of the next job to send


class BrokerClient:
    """DEALER client of the broker frontend.

    Parameters
    ----------
    url : broker frontend endpoint (``Broker.frontend_url``, ``tcp://HOST:PORT``).
    window : maximum number of unanswered jobs in flight from this client.
    batch : jobs per multipart message sent to the broker.
    heartbeat_s : ping interval while waiting [s]; ``broker_timeout_s``: silence that is fatal [s].
    first_batch : jobs in the first message of a :meth:`map` call (small, so that the broker and a
        worker start on the first job while the rest are still being encoded and decoded).
    first_yield_s : after that first message, the client sleeps this long [s] before it encodes
        the rest: a broker embedded in this process (a thread) needs the GIL to dispatch the first
        jobs, and would otherwise wait until the rest are encoded (~6 us per job). The rest are
        needed only when the first job is done. 0: no pause.
    curve : CURVE keys (client half) for a TCP/IPC broker started with keys; ignored for
        ``inproc://`` (same process).
    max_message_bytes : replies larger than this are dropped (the socket's ZMQ_MAXMSGSIZE is this
        + 1 MiB).
    """

    def __init__(
        self,
        url: str,
        *,
        name: str | None = None,
        window: int = 4096,
        batch: int = 64,
        heartbeat_s: float = 1.0,
        broker_timeout_s: float = 10.0,
        context: zmq.Context | None = None,
        first_batch: int = _FIRST_BATCH,
        first_yield_s: float = _FIRST_YIELD_S,
        curve: zcurve.CurveKeys | None = None,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
    ) -> None:
        self.url = url
        self.name = name or f"drv-{uuid.uuid4().hex[:8]}"
        self.window = window
        self.batch = max(1, batch)
        self.first_batch = max(1, first_batch)
        self.first_yield_s = max(0.0, first_yield_s)
        self.heartbeat_s = heartbeat_s
        self.broker_timeout_s = broker_timeout_s
        self._ctx = context or zmq.Context.instance()
        self._seq = 0
        self.sock = self._ctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.SNDHWM, 100_000)
        self.sock.setsockopt(zmq.RCVHWM, 100_000)
        self.sock.setsockopt(zmq.IDENTITY, self.name.encode())
        self.max_message_bytes = max_message_bytes
        self.sock.setsockopt(zmq.MAXMSGSIZE, max_message_bytes + MAX_HEADER_BYTES)
        self.curve = curve if not url.startswith("inproc://") else None
        if self.curve is not None:
            zcurve.secure_client(self.sock, self.curve)
        self.sock.connect(url)
        self.stats = {"rejected_messages": 0}
        self._peer_log = PeerLog(log)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close(0)

    def __enter__(self) -> BrokerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def new_id(self) -> str:
        """A fresh job id ``<client name>:<seq>``."""
        self._seq += 1
        return f"{self.name}:{self._seq}"

    def ping(self, timeout_s: float = 2.0) -> bool:
        """True if the broker answers a heartbeat within ``timeout_s``."""
        rid = self.new_id()
        try:
            self.sock.send_multipart(encode(Heartbeat(id=rid)), zmq.NOBLOCK)
        except zmq.Again:
            return False
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            if self.sock.poll(left * 1000):
                try:
                    msg = decode(self.sock.recv_multipart(copy=False), self.max_message_bytes)
                except ProtocolError as exc:
                    self._rejected(exc)
                    continue
                if isinstance(msg, Heartbeat) and msg.id == rid:
                    return True
        return False

    @overload
    def map(
        self,
        jobs: Sequence[Job],
        *,
        timeout_s: float | None = ...,
        raise_on_failure: Literal[True] = ...,
        cancel: Any = ...,
    ) -> list[Result]: ...

    @overload
    def map(
        self, jobs: Sequence[Job], *, timeout_s: float | None = ..., raise_on_failure: bool, cancel: Any = ...
    ) -> list[Result | Failure]: ...

    def map(
        self, jobs: Sequence[Job], *, timeout_s: float | None = None, raise_on_failure: bool = True, cancel: Any = None
    ) -> list[Result] | list[Result | Failure]:
        """Run ``jobs`` through the broker and return their results in job order.

        Jobs without an ``id`` get one. ``timeout_s`` bounds the whole call (default: no bound
        beyond the per-job timeouts enforced by the broker). Raises :class:`JobsFailed` if any job
        failed (unless ``raise_on_failure=False``: then failures are returned in place),
        :class:`BrokerUnavailable` if the broker stops answering, TimeoutError on ``timeout_s``.
        ``cancel`` (a :class:`threading.Event` or None): once set, the jobs still unanswered are
        cancelled at the broker (running ones stop between batches of DEM steps on their workers)
        and :class:`MapCancelled` is raised, within one heartbeat interval.
        """
        ids = [j.id or self.new_id() for j in jobs]  # the Job copies are made batch by batch
        index = {job_id: i for i, job_id in enumerate(ids)}
        if len(index) != len(jobs):
            raise ValueError("job ids in one map() call must be unique")
        call = _MapCall(jobs, ids, index)
        start = last_heard = last_ping = time.monotonic()
        deadline = start + timeout_s if timeout_s is not None else float("inf")
        while call.remaining:
            self._send_window(call)
            now = time.monotonic()
            self._check_open(call, cancel, now, deadline, last_heard, timeout_s)
            if now - last_ping > self.heartbeat_s:
                self._send_ping()
                last_ping = now
            if not self.sock.poll(min(self.heartbeat_s, max(deadline - now, 0.0)) * 1000):
                continue
            last_heard = self._receive(call, last_heard)
        if call.failures and raise_on_failure:
            raise JobsFailed(call.failures, [r if isinstance(r, Result) else None for r in call.out])
        return cast(list[Result | Failure], call.out)  # all answered: no None left

    def _send_window(self, call: _MapCall) -> None:
        """Send the call's next jobs, at most ``window`` unanswered, in batches of up to ``batch`` jobs
        per multipart message; the first is small, so that the broker dispatches the first jobs while
        the rest are encoded."""
        jobs, ids = call.jobs, call.ids
        room = min(len(jobs) - call.next_send, self.window - (call.next_send - (len(jobs) - call.remaining)))
        while room > 0:
            k = min(room, self.batch if call.next_send else min(self.batch, self.first_batch))
            try:
                self.sock.send_multipart(
                    encode_many(
                        [
                            j if j.id else _with_id(j, ids[i])
                            for i, j in enumerate(jobs[call.next_send : call.next_send + k], call.next_send)
                        ]
                    ),
                    zmq.NOBLOCK,
                )
            except zmq.Again:  # no connection to queue on (libzmq dropped it for good: a refused
                break  # CURVE handshake, an oversized frame): retried next turn; a silent
                # broker raises BrokerUnavailable in _check_open instead of a send blocking forever
            if call.next_send == 0 and k < room and self.first_yield_s > 0:
                time.sleep(self.first_yield_s)
            call.next_send += k
            room -= k

    def _check_open(
        self, call: _MapCall, cancel: Any, now: float, deadline: float, last_heard: float, timeout_s: float | None
    ) -> None:
        """Raise MapCancelled (after cancelling the open jobs at the broker) once ``cancel`` is set,
        TimeoutError past ``deadline``, BrokerUnavailable when the broker has been silent too long."""
        n, remaining = len(call.jobs), call.remaining
        if cancel is not None and cancel.is_set():
            open_ids = [call.ids[i] for i in range(call.next_send) if call.out[i] is None]
            if open_ids:
                self.cancel(jobs=open_ids)
            raise MapCancelled(f"map cancelled: {remaining} of {n} jobs unanswered")
        if now > deadline:
            raise TimeoutError(f"map: {remaining} of {n} jobs unanswered after {timeout_s} s")
        if now - last_heard > self.broker_timeout_s:
            raise BrokerUnavailable(
                f"broker at {self.url} silent for {self.broker_timeout_s} s ({remaining} of {n} jobs unanswered)"
            )

    def _send_ping(self) -> None:
        """Ping the broker (dropped if there is no connection to queue on)."""
        try:
            self.sock.send_multipart(encode(Heartbeat(id=f"{self.name}:ping")), zmq.NOBLOCK)
        except zmq.Again:
            pass

    def _receive(self, call: _MapCall, last_heard: float) -> float:
        """Take up to 1024 waiting messages into ``call``; returns when the broker was last heard
        (``time.monotonic()``, s)."""
        for _ in range(1024):
            try:
                frames = self.sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            last_heard = time.monotonic()
            for msg, _ in decode_many(frames, self.max_message_bytes):
                self._take(call, msg)
        return last_heard

    def _take(self, call: _MapCall, msg: Any) -> None:
        """Record one decoded answer (or ProtocolError) in ``call``."""
        if isinstance(msg, ProtocolError):  # the broker checked only the envelope:
            i = call.index.get(msg.request_id)  # a malformed result fails its job
            if i is None:  # about no job of this call: count, log, drop
                self._rejected(msg)
                return
            msg = Error(id=msg.request_id, code=msg.code, message=f"malformed answer: {msg}")
        i = call.index.get(msg.id)
        if isinstance(msg, Heartbeat) or i is None or call.out[i] is not None:
            return  # ping answers, and late answers of an earlier call
        if isinstance(msg, Result):
            call.out[i] = msg
        elif isinstance(msg, Failure):
            call.out[i] = call.failures[i] = msg
        elif isinstance(msg, Error):
            call.out[i] = call.failures[i] = Failure(id=msg.id, code=msg.code, error=msg.message)
        else:
            return
        call.remaining -= 1

    def _rejected(self, exc: ProtocolError) -> None:
        self.stats["rejected_messages"] += 1
        self._peer_log.warn(self.url, "rejected reply from the broker at %s: %s", self.url, exc)

    def cancel(self, run: str = "", jobs: Sequence[str] = ()) -> None:
        """Cancel the outstanding jobs of ``run`` and/or the given job ids (any client's)."""
        sock = self._ctx.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 2000)
        if self.curve is not None:
            zcurve.secure_client(sock, self.curve)
        try:
            sock.connect(self.url)
            sock.send_multipart(encode(Cancel(id=self.new_id(), run=run, jobs=list(jobs))))
        finally:
            sock.close()
