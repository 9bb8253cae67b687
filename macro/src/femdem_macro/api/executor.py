"""The executor contract: the callable that runs one scene (``femdem_macro.runner.execute``)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

__all__ = ["EventSink", "Executor", "default_executor"]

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

    def __call__(self, scene: Any, out_dir: Path, *, on_event: EventSink, cancel: threading.Event,
                 resume: bool = False, workers: int, store_url: str, broker_url: str) -> dict[str, Any]: ...


def default_executor(scene: Any, out_dir: Path, **kwargs: Any) -> dict[str, Any]:
    """The real two-scale driver, imported when a run starts (so the API starts without it)."""
    try:
        from femdem_macro.runner import execute
    except ImportError as exc:
        raise RuntimeError(f"run execution is not available in this installation: {exc}") from exc
    return execute(scene, out_dir, **kwargs)


