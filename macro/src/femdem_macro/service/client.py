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
from typing import Any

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

    def map(
        self, jobs: Sequence[Job], *, timeout_s: float | None = None, raise_on_failure: bool = True, cancel: Any = None
    ) -> list[Result | Failure]:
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
        out: list[Result | Failure | None] = [None] * len(jobs)
        failures: dict[int, Failure] = {}
        remaining = len(jobs)
        next_send = 0
        start = last_heard = last_ping = time.monotonic()
        deadline = start + timeout_s if timeout_s is not None else float("inf")
        while remaining:
            room = min(len(jobs) - next_send, self.window - (next_send - (len(jobs) - remaining)))
            while room > 0:  # batches of up to `batch` jobs per multipart message; the first is
                # small, so that the broker dispatches the first jobs while the rest are encoded
                k = min(room, self.batch if next_send else min(self.batch, self.first_batch))
                try:
                    self.sock.send_multipart(
                        encode_many(
                            [
                                j if j.id else _with_id(j, ids[i])
                                for i, j in enumerate(jobs[next_send : next_send + k], next_send)
                            ]
                        ),
                        zmq.NOBLOCK,
                    )
                except zmq.Again:  # no connection to queue on (libzmq dropped it for good: a refused
                    break  # CURVE handshake, an oversized frame): retried next turn; a silent
                    # broker raises BrokerUnavailable below instead of a send blocking forever
                if next_send == 0 and k < room and self.first_yield_s > 0:
                    time.sleep(self.first_yield_s)
                next_send += k
                room -= k
            now = time.monotonic()
            if cancel is not None and cancel.is_set():
                open_ids = [ids[i] for i in range(next_send) if out[i] is None]
                if open_ids:
                    self.cancel(jobs=open_ids)
                raise MapCancelled(f"map cancelled: {remaining} of {len(jobs)} jobs unanswered")
            if now > deadline:
                raise TimeoutError(f"map: {remaining} of {len(jobs)} jobs unanswered after {timeout_s} s")
            if now - last_heard > self.broker_timeout_s:
                raise BrokerUnavailable(
                    f"broker at {self.url} silent for {self.broker_timeout_s} s "
                    f"({remaining} of {len(jobs)} jobs unanswered)"
                )
            if now - last_ping > self.heartbeat_s:
                try:
                    self.sock.send_multipart(encode(Heartbeat(id=f"{self.name}:ping")), zmq.NOBLOCK)
                except zmq.Again:
                    pass
                last_ping = now
            if not self.sock.poll(min(self.heartbeat_s, max(deadline - now, 0.0)) * 1000):
                continue
            for _ in range(1024):
                try:
                    frames = self.sock.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                last_heard = time.monotonic()
                for msg, _ in decode_many(frames, self.max_message_bytes):
                    if isinstance(msg, ProtocolError):  # the broker checked only the envelope:
                        i = index.get(msg.request_id)  # a malformed result fails its job
                        if i is None:  # about no job of this call: count, log, drop
                            self._rejected(msg)
                            continue
                        msg = Error(id=msg.request_id, code=msg.code, message=f"malformed answer: {msg}")
                    i = index.get(msg.id)
                    if isinstance(msg, Heartbeat) or i is None or out[i] is not None:
                        continue  # ping answers, and late answers of an earlier call
                    if isinstance(msg, Result):
                        out[i] = msg
                    elif isinstance(msg, Failure):
                        out[i] = failures[i] = msg
                    elif isinstance(msg, Error):
                        out[i] = failures[i] = Failure(id=msg.id, code=msg.code, error=msg.message)
                    else:
                        continue
                    remaining -= 1
        if failures and raise_on_failure:
            raise JobsFailed(failures, [None if i in failures else r for i, r in enumerate(out)])
        return out  # type: ignore[return-value]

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
