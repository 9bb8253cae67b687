"""Run a scene end to end: the orchestration around the FE driver and the DEM scene runners.

``execute`` is the one entry point used by ``femdem run`` (embedded), the REST API's run manager
and the studies. It records the run (manifest with inputs, seed, versions), runs a two-scale scene
itself or hands a pure-DEM scene to the scene runner registered for its ``loading.type`` under
the entry-point group ``femdem.scene_runners`` (:mod:`femdem_protocol.runs`; femdem_rve registers
them, this package never imports it), writes ``results.json`` (curves, per-step records, mesh),
ParaView files and figures into the run folder, and reports progress through ``on_event``.
Curve conventions: :mod:`femdem_protocol.stress_measures`.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from femdem_protocol.run_files import write_json_atomic
from femdem_protocol.runs import SCENE_RUNNERS, RunCancelled, SceneRunner, scene_runner_name
from femdem_protocol.scene import Scene, scene_hash, scene_to_dict

from .plots import plot_results
from .run_record import RunRecord
from .run_two_scale import run_two_scale_scene

__all__ = ["execute", "scene_runner", "MissingSceneRunner", "RunCancelled"]

Event = dict[str, Any]

#: The distribution that registers the pure-DEM scene runners (named in the error when none is found).
DEM_RUNNERS_PACKAGE = "femdem-rve"


class MissingSceneRunner(LookupError):
    """No scene runner is installed for a pure-DEM scene's ``loading.type``."""


def scene_runner(scene: Scene) -> SceneRunner:
    """The runner registered under ``femdem.scene_runners`` for the pure-DEM ``scene``.

    Raises
    ------
    MissingSceneRunner
        If no installed package registers one (naming the package to install).
    """
    name = scene_runner_name(scene)
    found = entry_points(group=SCENE_RUNNERS, name=name)
    if not found:
        raise MissingSceneRunner(
            f"no scene runner for kind = 'dem' scenes with loading.type = '{name}': install the package "
            f"{DEM_RUNNERS_PACKAGE} (pip install femdem-rve, or -e ./rve-worker in a checkout), which "
            f"registers it under the entry-point group '{SCENE_RUNNERS}'"
        )
    return next(iter(found)).load()


def _standard_figures(summary: dict[str, Any], out_dir: Path) -> None:
    """Add the standard figures of the run's ``results.json`` (:func:`femdem_macro.plots.plot_results`)
    to a pure-DEM runner's ``summary`` that drew none of its own."""
    results = json.loads((out_dir / "results.json").read_text(encoding="utf-8"))
    summary["figures"] = [str(p) for p in plot_results(results, out_dir / "figures")]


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


def execute(
    scene: Scene,
    out_dir: Path,
    *,
    on_event: Callable[[Event], None] | None = None,
    cancel: threading.Event | None = None,
    resume: bool = False,
    workers: int = -1,
    store_url: str = "",
    broker_url: str = "",
    scene_path: Path | None = None,
) -> dict[str, Any]:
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
        Continue a run from its last committed step (same out_dir and store): the REST API's
        resume and ``femdem run --resume DIR`` both call this.

    Raises
    ------
    RunCancelled
        If ``cancel`` was set; the manifest then says 'cancelled'.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cancel = cancel or threading.Event()
    text = scene_path.read_text(encoding="utf-8") if scene_path is not None else None
    extra = {
        "resumed": bool(resume),
        "workers": workers,
        # what `femdem run --resume DIR` needs besides the scene: its file (relative paths in it
        # resolve against its folder) and the snapshot store ('' = the folder's own)
        "scene_path": str(scene_path.resolve()) if scene_path is not None else None,
        "store_url": store_url,
    }
    record = RunRecord(out_dir, scene_to_dict(scene), scene_hash(scene), text, extra=extra)
    base_dir = scene_path.parent if scene_path is not None else Path(".")
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    cost = dict.fromkeys(COST_KEYS, 0.0)
    on_event = _cost_totals(on_event, cost)
    _emit(on_event, {"type": "state", "state": "running"})
    try:
        if scene.kind == "dem":
            summary = scene_runner(scene)(scene, out_dir, on_event=on_event, cancel=cancel, base_dir=base_dir)
            if scene.output.figures and "figures" not in summary:
                _standard_figures(summary, out_dir)
        else:
            summary = run_two_scale_scene(
                scene,
                out_dir,
                on_event=on_event,
                cancel=cancel,
                resume=resume,
                workers=workers,
                store_url=store_url,
                broker_url=broker_url,
                base_dir=base_dir,
            )
    except RunCancelled:
        record.finish("cancelled", wall_time_s=time.perf_counter() - t0)
        _emit(on_event, {"type": "state", "state": "cancelled"})
        raise
    except KeyboardInterrupt:  # Ctrl-C: the steps committed so far stay resumable
        record.finish("interrupted", wall_time_s=time.perf_counter() - t0)
        _emit(on_event, {"type": "state", "state": "interrupted"})
        raise
    except BaseException as exc:
        if _from_interrupt(exc):  # a Ctrl-C that landed inside a compiled kernel: interrupted, resumable
            record.finish("interrupted", wall_time_s=time.perf_counter() - t0)
            _emit(on_event, {"type": "state", "state": "interrupted"})
            raise KeyboardInterrupt from exc
        record.finish("failed", error=f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0)
        _emit(on_event, {"type": "state", "state": "failed", "reason": str(exc)})
        raise
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["cost"] = cost  # the steps' breakdown summed: DEM, transport, store, FE, idle [s]
    summary.setdefault("core_seconds", summary.get("core_seconds", 0.0) + (time.process_time() - cpu0))
    _finish(record, summary, out_dir, on_event)
    return summary


def _from_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised from a KeyboardInterrupt (its cause or context chain): a SIGINT that
    arrives while a numba kernel runs comes back as the dispatcher's SystemError ("returned a result
    with an exception set") caused by the KeyboardInterrupt."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _finish(record: RunRecord, summary: dict[str, Any], out_dir: Path, on_event: Callable[[Event], None]) -> None:
    """Record a run that ended without an error: 'completed' when its loading program ended, else
    'stopped' (with the summary's ``stop`` reason); write ``summary.json`` and emit the final state."""
    finished = summary.get("completed", True) is not False  # completed only when the program ended
    record.finish("completed" if finished else "stopped", summary=summary)
    write_json_atomic(out_dir / "summary.json", summary)
    if finished:
        _emit(on_event, {"type": "state", "state": "completed", "summary": summary})
    else:
        stop = summary.get("stop")
        if not isinstance(stop, dict):
            stop = {}
        _emit(on_event, {"type": "state", "state": "stopped", "reason": stop.get("reason"), "summary": summary})
