"""``femdem run SCENE``: run a scene on the embedded default with a progress bar and a summary.

Exit codes: 0 the loading program finished (``completed``); 1 the run failed (an error while
running, the manifest says which); 2 invalid input (scene or option; nothing run); 3 the run
stopped before the loading program ended (``stopped``: e.g. the step fell below the smallest
increment at an inverted element; the reason is printed and in ``summary.json``, results up to
the last converged step are written); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from femdem_protocol.runs import RunCancelled

from .preflight import preflight
from .run_record import new_run_dir
from .runner import execute

__all__ = ["run_cli", "EXIT_COMPLETED", "EXIT_FAILED", "EXIT_INPUT", "EXIT_STOPPED", "EXIT_INTERRUPTED"]

EXIT_COMPLETED = 0
EXIT_FAILED = 1
EXIT_INPUT = 2
EXIT_STOPPED = 3
EXIT_INTERRUPTED = 130


def run_cli(scene, scene_path: Path, *, out_dir: Path | None, workers: int, store: str, broker: str) -> int:
    """Run with a rich progress bar; print the summary line and where the figures and ParaView files are."""
    con = Console(stderr=True)
    problems = preflight(scene, scene_path.parent)
    if problems:
        for e in problems:
            con.print(f"[red]invalid scene[/] {scene_path}: {e}", highlight=False, soft_wrap=True)
        return EXIT_INPUT
    try:
        if out_dir is None:
            out_dir = new_run_dir(scene.name)
        else:
            out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        con.print(f"[red]error:[/] --out: cannot create the results folder: {exc.strerror}", highlight=False)
        return EXIT_INPUT
    if workers < 0:
        workers = os.cpu_count() or 1
    cancel = threading.Event()
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=con, transient=False,
                        disable=not con.is_terminal)  # no bar into a pipe or a CI log: the summary line says it
    task = progress.add_task(scene.name, total=1.0, info="starting")

    def on_event(ev: dict) -> None:
        if ev["type"] == "step":
            info = (f"step {ev['step']}  ε1 = {100 * ev['axial_strain']:.2f} %  "
                    f"σ1−σ3 = {ev['deviatoric_stress'] / 1e3:.1f} kPa  Newton {ev['newton_iterations']}")
            progress.update(task, completed=min(1.0, ev["load_factor"]), info=info)
        elif ev["type"] == "log":
            progress.console.print(f"  {ev['message']}", highlight=False, soft_wrap=True)

    con.print(f"femdem: running [bold]{scene_path}[/] ({scene.kind}) into {out_dir} "
              f"with {workers} local worker{'s' if workers != 1 else ''}", highlight=False, soft_wrap=True)
    try:
        with progress:
            summary = execute(scene, out_dir, on_event=on_event, cancel=cancel, workers=workers, store_url=store,
                              broker_url=broker, scene_path=scene_path)
    except KeyboardInterrupt:
        con.print("[yellow]interrupted[/]")
        return EXIT_INTERRUPTED
    except RunCancelled:
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - reported to the user with the manifest path
        con.print(f"[red]run failed:[/] {type(exc).__name__}: {exc}\n  manifest: {out_dir / 'manifest.json'}")
        return EXIT_FAILED
    stop = summary.get("stop") or {}
    state = "completed" if summary.get("completed", True) else f"stopped: {stop.get('reason', '?')}"
    con.print(f"[bold]{state}[/]: {summary.get('steps', '-')} steps, wall time {summary['wall_time_s']:.1f} s, "
              f"core-seconds {summary.get('core_seconds', 0.0):.1f}", highlight=False, soft_wrap=True)
    print(f"results:  {out_dir / 'results.json'}")
    for p in summary.get("figures", []):
        if p.endswith(".png"):
            print(f"figure:   {p}")
    for p in summary.get("paraview", []):
        print(f"paraview: {p}")
    return EXIT_COMPLETED if summary.get("completed", True) else EXIT_STOPPED
