"""Every message of the femdem service protocol, defined once as a frozen dataclass.

Each class carries a class-level ``op`` name (the wire discriminator) and an ``id``: the request id.
For a :class:`Job` it is the job id; a :class:`Result` or :class:`Failure` carries the id of the job it
answers; an :class:`Error` carries the id of the offending message when it could be read.

Who sends what::

    driver client -> broker : Job, Cancel, Heartbeat
    broker -> driver client : Result, Failure, Error
    broker -> worker        : Job, Cancel, Heartbeat, Disconnect, Error
    worker -> broker        : Ready, Result, Failure, Heartbeat, Disconnect, Error

Arrays are float64 (SI units: ``dF`` and ``P`` are 2x2, ``P`` in Pa), bytes fields carry snapshots
or opaque payloads. The encoding lives in :mod:`femdem_protocol.wire`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "PROTOCOL_VERSION",
    "DEM_GP_MAX_RUNS",
    "Message",
    "Job",
    "Result",
    "Failure",
    "Ready",
    "Heartbeat",
    "Cancel",
    "Disconnect",
    "Error",
    "MESSAGE_TYPES",
    "POSITIVE_FINITE",
    "AT_LEAST_0",
    "AT_LEAST_1",
]

#: (major, minor). A receiver refuses a different major version with an explicit :class:`Error`;
#: a newer minor version may add optional fields, which older receivers ignore.
PROTOCOL_VERSION: tuple[int, int] = (1, 0)

#: most DEM runs in one ``dem-gp`` job: 1 base + 8 perturbed (the central-difference tangent)
DEM_GP_MAX_RUNS: int = 9


#: field bounds, checked by :mod:`femdem_protocol.wire` when a message is decoded (every int field is
#: also checked to be in the int64 range, every list[str] / dict[str, ...] field for str elements / keys)
POSITIVE_FINITE = {"finite": True, "gt": 0.0}
AT_LEAST_0 = {"ge": 0}
AT_LEAST_1 = {"ge": 1}


@dataclass(frozen=True, slots=True, eq=False)
class Message:
    """Base of all messages: ``id`` is the request id (may be empty)."""

    op: ClassVar[str] = ""
    id: str = ""

    def __eq__(self, other: object) -> bool:
        """Field-wise equality; arrays compare by dtype, shape and values."""
        if type(other) is not type(self):
            return NotImplemented
        for name in self.__dataclass_fields__:
            a, b = getattr(self, name), getattr(other, name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
                    return False
                if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, slots=True, eq=False)
class Job(Message):
    """One RVE evaluation: run job ``kind`` on the snapshot at ``snapshot_key`` with increment ``dF``.

    Parameters
    ----------
    id : job id, unique per driver client (e.g. ``"<client>:<seq>"``).
    kind : registered job kind on the worker (``"noop"``, ``"dem"``).
    run, gp, step : run id, Gauss-point index and load step the job belongs to (``-1`` if none).
    attempt : dispatch attempt, 0 for the first; set by the broker on re-dispatch.
    timeout_s : wall-clock limit of one attempt on a worker [s].
    snapshot_key : store key of the committed input snapshot (``None``: no input snapshot).
    trial_key : store key the trial snapshot is written to (``None``: do not store the output).
    params : kind-specific parameters as a plain map (for ``dem``: the DemParams fields).
    dF : deformation-gradient increment, shape (2, 2), dimensionless; for ``dem-gp`` (a Gauss
        point's base run and its perturbed runs in one job) a stack (k, 2, 2), base first,
        ``k <= DEM_GP_MAX_RUNS``.
    data : optional inline payload (used by ``noop`` echo jobs).
    """

    op: ClassVar[str] = "job"
    kind: str = "noop"
    run: str = ""
    gp: int = -1
    step: int = -1
    attempt: int = field(default=0, metadata=AT_LEAST_0)
    timeout_s: float = field(default=60.0, metadata=POSITIVE_FINITE)
    snapshot_key: str | None = None
    trial_key: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    dF: np.ndarray | None = None
    data: bytes | None = None


@dataclass(frozen=True, slots=True, eq=False)
class Result(Message):
    """Successful answer to the :class:`Job` with the same ``id``.

    ``P`` is the first Piola-Kirchhoff stress, shape (2, 2) [Pa] (a ``dem-gp`` job: (k, 2, 2), one
    per run of its ``dF`` stack, and ``info["runs"]`` the perturbed runs' diagnostics); ``trial_key`` the key actually
    written (with an attempt suffix after a retry); ``info`` diagnostics (steps, time, ...).
    """

    op: ClassVar[str] = "result"
    P: np.ndarray | None = None
    trial_key: str | None = None
    info: dict[str, Any] = field(default_factory=dict)
    worker: str = ""
    attempt: int = 0
    data: bytes | None = None


@dataclass(frozen=True, slots=True, eq=False)
class Failure(Message):
    """The job ``id`` failed: ``code`` (``error``, ``timeout``, ``poison``, ``cancelled``, ...).

    ``attempt`` is the attempt that failed (sent by a worker); ``attempts`` the number of attempts
    made in total (sent by the broker when it gives up); ``retryable`` asks the broker to retry.
    """

    op: ClassVar[str] = "failure"
    code: str = "error"
    error: str = ""
    retryable: bool = False
    attempt: int = 0
    attempts: int = 0
    worker: str = ""


@dataclass(frozen=True, slots=True, eq=False)
class Ready(Message):
    """A worker announces itself: ``capacity`` jobs in flight, ``threads`` of them computed at once."""

    op: ClassVar[str] = "ready"
    worker: str = ""
    capacity: int = field(default=1, metadata=AT_LEAST_1)
    threads: int = field(default=1, metadata=AT_LEAST_1)
    kinds: list[str] = field(default_factory=list)
    host: str = ""
    pid: int = 0


@dataclass(frozen=True, slots=True, eq=False)
class Heartbeat(Message):
    """Liveness signal, sent both ways when nothing else was sent for one heartbeat interval."""

    op: ClassVar[str] = "heartbeat"


@dataclass(frozen=True, slots=True, eq=False)
class Cancel(Message):
    """Cancel every outstanding job of ``run`` and/or the listed job ids."""

    op: ClassVar[str] = "cancel"
    run: str = ""
    jobs: list[str] = field(default_factory=list)


@dataclass(frozen=True, slots=True, eq=False)
class Disconnect(Message):
    """A peer leaves. ``handback``: job ids returned unstarted (the broker re-dispatches them).

    ``final=False`` means the worker is draining: it still finishes its running jobs and then sends
    a final Disconnect. Broker -> worker it means "you are unknown, register again".
    """

    op: ClassVar[str] = "disconnect"
    reason: str = ""
    handback: list[str] = field(default_factory=list)
    final: bool = True


@dataclass(frozen=True, slots=True, eq=False)
class Error(Message):
    """Explicit error reply to a message that could not be accepted (``code``: ``version``,
    ``malformed``, ``unknown_op``, ``oversized``, ``duplicate``, ``unexpected`` ...)."""

    op: ClassVar[str] = "error"
    code: str = "malformed"
    message: str = ""


#: op name -> message class
MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.op: cls for cls in (Job, Result, Failure, Ready, Heartbeat, Cancel, Disconnect, Error)
}
