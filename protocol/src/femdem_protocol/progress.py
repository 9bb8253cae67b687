"""Progress bars (rich) and the final summary line of the long CLI commands.

One pattern for every long command (``femdem bench ...``, ``femdem reproduce ...``)::

    with command_progress("femdem bench hard", total=len(cases), unit="cases") as bar:
        for case in cases:
            ...
            bar.advance(info=case)

Code deep inside a study does not need the bar passed down: the module-level :func:`advance`
advances the bar of the innermost active :func:`command_progress` and is a no-op without one (a
library call, a test). :func:`run_events` gives an ``on_event`` callback for
:func:`femdem_macro.runner.execute` that counts the converged macro steps and shows the current one.

On exit the summary line is printed: ``<title> completed: <steps> steps (<done>/<total> <unit>),
wall time <s> s, core-seconds <s>``. *steps* are the simulation steps reported (macro steps of the
runs, DEM steps of the studies), or the units done when nothing reports steps. *core-seconds* are
the CPU time (user + system) of this process and of its finished child processes (local DEM
workers) since the start, from ``getrusage(RUSAGE_SELF)`` + ``getrusage(RUSAGE_CHILDREN)``.

When stderr is not a terminal (CI, a pipe) no bar is drawn: the log stays readable, with only the
lines the command logs itself (:func:`log`) and the summary line, unwrapped.
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["CommandProgress", "command_progress", "advance", "log", "run_events", "current", "core_seconds"]


def core_seconds() -> float:
    """CPU time [s] (user + system) of this process plus its terminated, waited-for children."""
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


class CommandProgress:
    """A rich bar over ``total`` units of work (cases, runs; ``None``: unknown) and the counters of
    the summary line. Made by :func:`command_progress`, which starts and stops it."""

    def __init__(self, title: str, total: int | None, unit: str = "cases", console: Console | None = None):
        self.title, self.unit = title, unit
        self.total = total
        self.done = 0
        self.steps = 0
        self._steps_reported = False
        self.console = console or Console(stderr=True)
        # no terminal (CI, a pipe): no bar at all, only the logged lines and the summary line
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            console=self.console,
            disable=not self.console.is_terminal,
        )
        self._task = self._progress.add_task(title, total=total, info="")
        self._t0 = time.perf_counter()
        self._cpu0 = core_seconds()

    # -- what the commands call ----------------------------------------------------------------
    def advance(self, n: int = 1, *, info: str | None = None, steps: int | None = None) -> None:
        """``n`` more units done; ``info`` replaces the text after the bar; ``steps`` adds simulation steps."""
        self.done += n
        if steps is not None:
            self.add_steps(steps)
        kw: dict[str, Any] = {"advance": n}
        if info is not None:
            kw["info"] = info
        self._progress.update(self._task, **kw)

    def add_steps(self, n: int) -> None:
        """Count ``n`` simulation steps (macro or DEM) for the summary line."""
        self.steps += int(n)
        self._steps_reported = True

    def set_total(self, total: int | None) -> None:
        """The number of units, once known."""
        self.total = total
        self._progress.update(self._task, total=total)

    def set_info(self, info: str) -> None:
        """Replace the text after the bar (the current case, step, ...)."""
        self._progress.update(self._task, info=info)

    def log(self, message: str) -> None:
        """A line above the bar (also in a CI log)."""
        self._progress.console.print(message, highlight=False, markup=False, soft_wrap=True)

    def on_event(self, ev: dict) -> None:
        """``on_event`` for :func:`femdem_macro.runner.execute`: counts macro steps, shows the last one."""
        if ev.get("type") == "step":
            self.add_steps(1)
            self.set_info(f"step {ev['step']}  ε1 = {100 * ev['axial_strain']:.2f} %")

    # -- the summary -----------------------------------------------------------------------------
    def wall_s(self) -> float:
        """Wall time since the start [s]."""
        return time.perf_counter() - self._t0

    def core_s(self) -> float:
        """Core-seconds since the start (see :func:`core_seconds`)."""
        return core_seconds() - self._cpu0

    def summary_line(self, status: str = "completed") -> str:
        """``<title> <status>: N steps (done/total unit), wall time W s, core-seconds C``."""
        steps = self.steps if self._steps_reported else self.done
        of = f"{self.done}/{self.total}" if self.total is not None else f"{self.done}"
        return (
            f"{self.title} {status}: {steps} steps ({of} {self.unit}), wall time {self.wall_s():.1f} s, "
            f"core-seconds {self.core_s():.1f}"
        )


_ACTIVE: list[CommandProgress] = []


@contextmanager
def command_progress(
    title: str, total: int | None, *, unit: str = "cases", console: Console | None = None
) -> Iterator[CommandProgress]:
    """Show a bar while the block runs, then print the summary line (also when it fails)."""
    bar = CommandProgress(title, total, unit, console)
    _ACTIVE.append(bar)
    status = "failed"
    try:
        with bar._progress:
            yield bar
        status = "completed"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        _ACTIVE.remove(bar)
        bar.console.print(bar.summary_line(status), highlight=False, markup=False, soft_wrap=True)


def current() -> CommandProgress | None:
    """The innermost active bar, or None."""
    return _ACTIVE[-1] if _ACTIVE else None


def advance(n: int = 1, *, info: str | None = None, steps: int | None = None) -> None:
    """Advance the active bar (see :meth:`CommandProgress.advance`); nothing without one."""
    bar = current()
    if bar is not None:
        bar.advance(n, info=info, steps=steps)


def log(message: str) -> None:
    """A line above the active bar; nothing without one."""
    bar = current()
    if bar is not None:
        bar.log(message)


def run_events() -> Callable[[dict], None] | None:
    """The active bar's ``on_event`` for :func:`femdem_macro.runner.execute`, or None."""
    bar = current()
    return bar.on_event if bar is not None else None
