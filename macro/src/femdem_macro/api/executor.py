"""The executor contract: the callable that runs one scene (``femdem_macro.runner.execute``)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

__all__ = ["EventSink", "Executor", "default_executor", "is_retryable", "failure_summary"]

EventSink = Callable[[dict[str, Any]], None]


class Executor(Protocol):
    """Runs one validated scene into ``out_dir``; the contract of ``femdem_macro.runner.execute``.

    Calls ``on_event`` with ``{"type": "step", "step", "load_factor", "axial_strain",
    "deviatoric_stress" (Pa), "volumetric_strain", "newton_iterations", "dt", "wall_time_s",
    "cost": {"dem_s", "transport_s", "store_s", "fe_s", "idle_s"} (s, this step)}`` after each
    converged step and ``{"type": "log", "message"}`` as it likes. Returns a summary dict when
    finished or when ``cancel`` was set; raises on failure. With ``resume=True`` it continues from
    what an earlier, interrupted call left in ``out_dir``.
    """

    def __call__(
        self,
        scene: Any,
        out_dir: Path,
        *,
        on_event: EventSink,
        cancel: threading.Event,
        resume: bool = False,
        workers: int,
        store_url: str,
        broker_url: str,
    ) -> dict[str, Any]: ...


def default_executor(scene: Any, out_dir: Path, **kwargs: Any) -> dict[str, Any]:
    """The real two-scale driver, imported when a run starts (so the API starts without it)."""
    try:
        from femdem_macro.runner import execute
    except ImportError as exc:
        raise RuntimeError(f"run execution is not available in this installation: {exc}") from exc
    return execute(scene, out_dir, **kwargs)


# Failures that a resume can cure: the snapshot store or the broker was unreachable. Named by
# module and class so that this module imports neither redis nor the service.
_OUTAGES = frozenset(
    {
        "redis.exceptions.ConnectionError",
        "redis.exceptions.TimeoutError",
        "femdem_protocol.store.base.DurabilityError",
        "femdem_macro.service.client.BrokerUnavailable",
        "femdem_protocol.broker.loop.BrokerStopped",
    }
)
_OUTAGE_NAMES = frozenset(name.rsplit(".", 1)[1] for name in _OUTAGES) | {
    "ConnectionError",
    "TimeoutError",
    "ConnectionRefusedError",
}


def _is_outage(exc: BaseException) -> bool:
    if isinstance(exc, (ConnectionError, TimeoutError)):  # the builtin OSErrors of a refused or lost socket
        return True
    if {f"{c.__module__}.{c.__qualname__}" for c in type(exc).__mro__} & _OUTAGES:
        return True
    failures = getattr(exc, "failures", None)  # JobsFailed: every job lost to an outage on its worker
    if type(exc).__name__ == "JobsFailed" and isinstance(failures, dict) and failures:
        return all(str(getattr(f, "error", "")).split(":", 1)[0] in _OUTAGE_NAMES for f in failures.values())
    return False


def is_retryable(exc: BaseException) -> bool:
    """Whether a run that failed with ``exc`` may finish when resumed from its last committed step.

    True when ``exc`` or an exception it was raised from is an outage of the snapshot store or the
    broker (a refused or lost connection, a timeout, ``DurabilityError``, ``BrokerUnavailable``);
    false for a bad scene, a numerical failure or a bug, which a resume would only repeat.
    """
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        if _is_outage(current):
            return True
        current = current.__cause__ or current.__context__
    return False


def failure_summary(exc: BaseException) -> dict[str, Any]:
    """The summary a failed run keeps: ``{"failure": {"type", "retryable"}}`` (resume reads it)."""
    return {"failure": {"type": type(exc).__name__, "retryable": is_retryable(exc)}}
