"""Every message of the femdem service protocol, defined once as a frozen dataclass.

Each class carries a class-level ``op`` name (the wire discriminator) and an ``id``: the request id.
For a :class:`Job` it is the job id; a :class:`Result` or :class:`Failure` carries the id of the job it
answers; an :class:`Error` carries the id of the offending message when it could be read.

Who sends what::

    driver client -> broker : Job, Cancel, Heartbeat
    broker -> driver client : Result, Failure, Error
    broker -> worker        : Job, Cancel, Heartbeat, Disconnect, Error
    worker -> broker        : Ready, Result, Failure, Heartbeat, Disconnect, Error

Arrays are float64 in SI units with stated shapes: a job's ``dF`` is always a stack (k, 2, 2) of
deformation-gradient increments (the base run first, then its perturbed runs), a result's ``P`` the
stack (k, 2, 2) of first Piola-Kirchhoff stresses [Pa] in the same order. Bytes fields carry
snapshots or opaque payloads. The encoding lives in :mod:`femdem_protocol.wire`, which checks every
array's shape against its field's ``metadata["shape"]`` when a message is decoded.

Protocol 2.0 (issue 19): the job options that travelled as reserved ``params`` entries
(``_tangent``, ``_mode``, ``_substeps_like``, ``_trace``) are typed :class:`Job` fields, ``dF`` is
always stacked (the ``dem-gp`` kind is gone: a ``dem`` job of k runs), and a :class:`Result` carries
the contact-network tangent and the perturbed runs' diagnostics as fields instead of ``info`` entries.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "PROTOCOL_VERSION",
    "DEM_GP_MAX_RUNS",
    "JOB_MODES",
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
    "INCREMENT_STACK",
    "TANGENT_SHAPE",
    "SUBSTEPS_SHAPE",
]

#: (major, minor). A receiver refuses a different major version with an explicit :class:`Error`;
#: a newer minor version may add optional fields, which older receivers ignore.
PROTOCOL_VERSION: tuple[int, int] = (2, 0)

#: most DEM runs in one job: 1 base + 8 perturbed (the central-difference tangent)
DEM_GP_MAX_RUNS: int = 9

#: values of :attr:`Job.mode` (None: the worker's default for the parameters)
JOB_MODES: tuple[str, ...] = ("relax", "fixed")


#: field bounds, checked by :mod:`femdem_protocol.wire` when a message is decoded (every int field is
#: also checked to be in the int64 range, every list[str] / dict[str, ...] field for str elements / keys)
POSITIVE_FINITE = {"finite": True, "gt": 0.0}
AT_LEAST_0 = {"ge": 0}
AT_LEAST_1 = {"ge": 1}
#: array shapes (``None``: any length, bounded by ``rows``), checked by the decoder
INCREMENT_STACK = {"shape": (None, 2, 2), "rows": (1, DEM_GP_MAX_RUNS)}
TANGENT_SHAPE = {"shape": (2, 2, 2, 2)}
SUBSTEPS_SHAPE = {"shape": (2, 2)}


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
    """One RVE evaluation of a Gauss point: run job ``kind`` on the snapshot at ``snapshot_key``
    with the increments ``dF``.

    Parameters
    ----------
    id : job id, unique per driver client (e.g. ``"<client>:<seq>"``).
    kind : registered job kind on the worker (``"noop"``, ``"dem"``).
    run, gp, step : run id, Gauss-point index and load step the job belongs to (``-1`` if none).
    attempt : dispatch attempt, 0 for the first; set by the broker on re-dispatch.
    timeout_s : wall-clock limit of one attempt on a worker [s].
    snapshot_key : store key of the committed input snapshot (``None``: no input snapshot).
    trial_key : store key the base run's trial snapshot is written to (``None``: do not store it).
    params : kind-specific physical parameters as a plain map (for ``dem``: the DemParams fields).
    dF : deformation-gradient increments, shape (k, 2, 2), dimensionless, ``1 <= k <=
        DEM_GP_MAX_RUNS``: ``dF[0]`` is the base run (its snapshot goes to ``trial_key``),
        ``dF[1:]`` its perturbed runs (the finite-difference tangent, paper eq. 6: k = 1 + 4 forward,
        1 + 8 central), all from the same input snapshot, storing nothing.
    tangent : also return the contact-network tangent of the base run (:attr:`Result.tangent`).
    mode : ``"relax"``, ``"fixed"`` (:data:`JOB_MODES`) or None (the parameters decide).
    substeps_like : (2, 2) increment whose loading sub-step count every run of the job uses, or
        None: ``dF[0]``'s (perturbed runs always load in their base run's sub-steps, so that ε
        cannot add a sub-step and a jump / ε to the tangent).
    trace : add ``info["trace"]``, perf_counter stamps of the job's stages (benchmarks).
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
    tangent: bool = False
    mode: str | None = field(default=None, metadata={"in": JOB_MODES})
    trace: bool = False
    dF: np.ndarray | None = field(default=None, metadata=INCREMENT_STACK)
    substeps_like: np.ndarray | None = field(default=None, metadata=SUBSTEPS_SHAPE)
    data: bytes | None = None

    @property
    def n_runs(self) -> int:
        """k, the DEM runs of the job (0 without ``dF``)."""
        return 0 if self.dF is None else int(self.dF.shape[0])


@dataclass(frozen=True, slots=True, eq=False)
class Result(Message):
    """Successful answer to the :class:`Job` with the same ``id``.

    ``P`` is the stack (k, 2, 2) of first Piola-Kirchhoff stresses [Pa], one per run of the job's
    ``dF`` in the same order; ``tangent`` the base run's contact-network tangent ``A[i, J, k, L]``
    (2, 2, 2, 2) [Pa] when the job asked for it; ``trial_key`` the key actually written (with an
    attempt suffix after a retry); ``info`` the base run's diagnostics (``converged``, ``steps``,
    ``time_s``, ...) and the job's totals (``dem_s``, ``dem_cpu_s``, ``store_s`` [s]); ``runs`` the
    perturbed runs' diagnostics (k - 1 maps).
    """

    op: ClassVar[str] = "result"
    P: np.ndarray | None = field(default=None, metadata=INCREMENT_STACK)
    tangent: np.ndarray | None = field(default=None, metadata=TANGENT_SHAPE)
    trial_key: str | None = None
    info: dict[str, Any] = field(default_factory=dict)
    runs: list[dict[str, Any]] = field(default_factory=list)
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
