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
from collections.abc import Callable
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


def _results_folder(name: str, out_dir: Path | None) -> Path:
    """``out_dir`` (created) or a new ``out/<name>-<time>`` folder; OSError if it cannot be created."""
    if out_dir is None:
        return new_run_dir(name)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def _progress_bar(con: Console, name: str) -> tuple[Progress, Callable[[dict], None]]:
    """A rich progress bar (none into a pipe or a CI log: the summary line says it) and the ``on_event``
    that advances it on ``step`` events and prints ``log`` events."""
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        console=con,
        transient=False,
        disable=not con.is_terminal,
    )
    task = progress.add_task(name, total=1.0, info="starting")

    def on_event(ev: dict) -> None:
        if ev["type"] == "step":
            info = (
                f"step {ev['step']}  ε1 = {100 * ev['axial_strain']:.2f} %  "
                f"σ1−σ3 = {ev['deviatoric_stress'] / 1e3:.1f} kPa  Newton {ev['newton_iterations']}"
            )
            progress.update(task, completed=min(1.0, ev["load_factor"]), info=info)
        elif ev["type"] == "log":
            progress.console.print(f"  {ev['message']}", highlight=False, soft_wrap=True)

    return progress, on_event


def _print_summary(con: Console, summary: dict, out_dir: Path) -> None:
    """The summary line, then where the results, figures (PNG) and ParaView files are."""
    stop = summary.get("stop") or {}
    state = "completed" if summary.get("completed", True) else f"stopped: {stop.get('reason', '?')}"
    con.print(
        f"[bold]{state}[/]: {summary.get('steps', '-')} steps, wall time {summary['wall_time_s']:.1f} s, "
        f"core-seconds {summary.get('core_seconds', 0.0):.1f}",
        highlight=False,
        soft_wrap=True,
    )
    print(f"results:  {out_dir / 'results.json'}")
    for p in summary.get("figures", []):
        if p.endswith(".png"):
            print(f"figure:   {p}")
    for p in summary.get("paraview", []):
        print(f"paraview: {p}")


def run_cli(scene, scene_path: Path, *, out_dir: Path | None, workers: int, store: str, broker: str) -> int:
    """Run with a rich progress bar; print the summary line and where the figures and ParaView files are."""
    con = Console(stderr=True)
    problems = preflight(scene, scene_path.parent)
    if problems:
        for e in problems:
            con.print(f"[red]invalid scene[/] {scene_path}: {e}", highlight=False, soft_wrap=True)
        return EXIT_INPUT
    try:
        out_dir = _results_folder(scene.name, out_dir)
    except OSError as exc:
        con.print(f"[red]error:[/] --out: cannot create the results folder: {exc.strerror}", highlight=False)
        return EXIT_INPUT
    if workers < 0:
        workers = os.cpu_count() or 1
    progress, on_event = _progress_bar(con, scene.name)
    con.print(
        f"femdem: running [bold]{scene_path}[/] ({scene.kind}) into {out_dir} "
        f"with {workers} local worker{'s' if workers != 1 else ''}",
        highlight=False,
        soft_wrap=True,
    )
    try:
        with progress:
            summary = execute(
                scene,
                out_dir,
                on_event=on_event,
                cancel=threading.Event(),
                workers=workers,
                store_url=store,
                broker_url=broker,
                scene_path=scene_path,
            )
    except KeyboardInterrupt:
        con.print("[yellow]interrupted[/]")
        return EXIT_INTERRUPTED
    except RunCancelled:
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - reported to the user with the manifest path
        con.print(f"[red]run failed:[/] {type(exc).__name__}: {exc}\n  manifest: {out_dir / 'manifest.json'}")
        return EXIT_FAILED
    _print_summary(con, summary, out_dir)
    return EXIT_COMPLETED if summary.get("completed", True) else EXIT_STOPPED
