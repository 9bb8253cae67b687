"""Run a scene end to end: the orchestration around the FE driver and the DEM engine.

``execute`` is the one entry point used by ``femdem run`` (embedded), the REST API's run manager
and the studies. It records the run (manifest with inputs, seed, versions), runs a pure-DEM or a
two-scale scene, writes ``results.json`` (curves, per-step records, mesh), ParaView files and
figures into the run folder, and reports progress through ``on_event``.

Curve conventions (``results.json``): compression positive, as in soil mechanics —
``axial_strain`` = −(F̄_yy − 1), ``volumetric_strain`` = 1 − det F̄ (contraction positive),
``deviatoric_stress`` = σ1 − σ3 (principal values of the average Cauchy stress), ``mean_stress``
= −tr σ / 2, all in SI (Pa).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from femdem_protocol.scene import Scene, scene_hash, scene_to_dict

from .run_record import RunRecord, write_json_atomic

__all__ = ["execute", "RunCancelled", "stress_measures"]

Event = dict[str, Any]


class RunCancelled(Exception):
    """Raised inside a run when its cancel event is set; the run stops after the current step."""


def stress_measures(sigma: np.ndarray) -> tuple[float, float]:
    """(σ1 − σ3, p) of a 2×2 Cauchy stress (tension positive in, compression positive out) [Pa]."""
    s = 0.5 * (sigma + sigma.T)
    ev = np.linalg.eigvalsh(s)
    return float(ev[1] - ev[0]), float(-0.5 * (ev[0] + ev[1]))


def _emit(on_event: Callable[[Event], None] | None, event: Event) -> None:
    if on_event is not None:
        on_event(event)


COST_KEYS = ("dem_s", "transport_s", "store_s", "fe_s", "idle_s")


def _cost_totals(on_event: Callable[[Event], None] | None, totals: dict[str, float]) -> Callable[[Event], None]:
    """``on_event`` that also adds each step event's ``cost`` (seconds of that step) to ``totals``."""
    def forward(event: Event) -> None:
        if event.get("type") == "step":
            for k in COST_KEYS:
                totals[k] += float((event.get("cost") or {}).get(k, 0.0) or 0.0)
        _emit(on_event, event)
    return forward


def execute(scene: Scene, out_dir: Path, *, on_event: Callable[[Event], None] | None = None,
            cancel: threading.Event | None = None, resume: bool = False, workers: int = -1,
            store_url: str = "", broker_url: str = "", scene_path: Path | None = None) -> dict[str, Any]:
    """Run ``scene`` with results in ``out_dir``; returns the summary (also in ``manifest.json``).

    Parameters
    ----------
    workers : int
        Local DEM worker processes for RVE jobs: -1 = one per core, 0 = in this process (no
        ZeroMQ), N > 0 = N processes. Ignored when ``broker_url`` is the frontend of a broker
        running in this process (``femdem serve``, :mod:`femdem_macro.service.shared`): the run
        then sends its jobs to it and its registered workers.
    broker_url : str
        That shared broker's frontend, or the endpoint an embedded broker binds for its workers.
    store_url : str
        Snapshot store (``local:PATH`` or ``redis://HOST:PORT/DB``); default ``local:out_dir/store``.
    resume : bool
        Continue a run from its last committed step (same out_dir and store).

    Raises
    ------
    RunCancelled
        If ``cancel`` was set; the manifest then says 'cancelled'.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cancel = cancel or threading.Event()
    text = scene_path.read_text(encoding="utf-8") if scene_path is not None else None
    record = RunRecord(out_dir, scene_to_dict(scene), scene_hash(scene), text,
                       extra={"resumed": bool(resume), "workers": workers})
    base_dir = scene_path.parent if scene_path is not None else Path(".")
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    cost = dict.fromkeys(COST_KEYS, 0.0)
    on_event = _cost_totals(on_event, cost)
    _emit(on_event, {"type": "state", "state": "running"})
    try:
        if scene.kind == "dem":
            from .run_dem import run_dem_scene

            summary = run_dem_scene(scene, out_dir, on_event=on_event, cancel=cancel, base_dir=base_dir)
        else:
            from .run_two_scale import run_two_scale_scene

            summary = run_two_scale_scene(scene, out_dir, on_event=on_event, cancel=cancel, resume=resume,
                                          workers=workers, store_url=store_url, broker_url=broker_url,
                                          base_dir=base_dir)
    except RunCancelled:
        record.finish("cancelled", wall_time_s=time.perf_counter() - t0)
        _emit(on_event, {"type": "state", "state": "cancelled"})
        raise
    except BaseException as exc:
        record.finish("failed", error=f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0)
        _emit(on_event, {"type": "state", "state": "failed", "reason": str(exc)})
        raise
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["cost"] = cost  # the steps' breakdown summed: DEM, transport, store, FE, idle [s]
    summary.setdefault("core_seconds", summary.get("core_seconds", 0.0) + (time.process_time() - cpu0))
    finished = summary.get("completed", True) is not False  # completed only when the program ended
    record.finish("completed" if finished else "stopped", summary=summary)
    write_json_atomic(out_dir / "summary.json", summary)
    if finished:
        _emit(on_event, {"type": "state", "state": "completed", "summary": summary})
    else:
        stop = summary.get("stop") if isinstance(summary.get("stop"), dict) else {}
        _emit(on_event, {"type": "state", "state": "stopped", "reason": stop.get("reason"), "summary": summary})
    return summary
