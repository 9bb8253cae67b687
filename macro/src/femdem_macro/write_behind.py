"""Durability work of a run done in order in one background thread, beside the next step.

After a converged macro step the driver must make the step durable: commit the Gauss points' RVE
snapshots (the local store fsyncs the 16 snapshots one after the other, then its directory and its
index: 56 ms of 68 ms per step on this host), then write ``progress.json`` and ``checkpoint.npz``
(one fsync each), then report the step. None of it is needed by the next step's Newton
iterations, which read the (already visible) trial snapshots the commit points to.
:class:`WriteBehind` runs these tasks in submission order in one thread, so that they overlap the
next step's RVE jobs (fsync and file writes release the GIL) instead of adding ~70-80 ms to every
step.

Guarantees, the same as when the tasks ran inline:

* order: a task starts only after the previous one has finished (a checkpoint is written only
  after the commit it refers to is durable);
* a failed task stops the queue: later tasks are skipped (no checkpoint after a failed commit) and
  the error is raised by the next :meth:`~WriteBehind.submit` or :meth:`~WriteBehind.flush`;
* bounded lag: :meth:`~WriteBehind.submit` waits while ``max_pending`` tasks are unfinished (a run
  submits 2 per step: the commit, then the records), so durability trails the computation by at
  most ``max_pending / 2`` steps; the slack lets long steps (many Newton iterations) make up for
  short ones when the writes take about as long as a step;
* :meth:`~WriteBehind.flush` returns once everything submitted is done (the run calls it before a
  cancellation stop and before ``results.json``, and :meth:`~WriteBehind.close` also after an error).

A crash may leave the checkpoint a few steps behind the last converged step (the inline writes
would have had it at that step): a resume recomputes those steps from the last checkpoint, whose
commit is durable. The store's committed step is never more than one step ahead of the
checkpoint (commit n + 1 is queued behind the records of step n), as after a crash between the
inline commit and the checkpoint, which a resume handles (it recommits that step).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

__all__ = ["WriteBehind"]


class WriteBehind:
    """FIFO of callables run one at a time in a background thread.

    Parameters
    ----------
    max_pending : int
        Unfinished tasks (queued or running) above which :meth:`submit` waits (>= 1).

    Attributes
    ----------
    busy_s : float
        Wall time [s] the thread spent running tasks.
    cpu_s : float
        CPU time [s] of this thread in the tasks (the rest of ``busy_s`` is waiting, e.g. for
        fsync): on a host whose cores the RVE workers fill, the CPU part slows them down.
    wait_s : float
        Wall time [s] the submitting thread spent waiting in :meth:`submit` and :meth:`flush`.
    tasks : int
        Tasks run.
    """

    def __init__(self, max_pending: int = 2, name: str = "femdem-write-behind") -> None:
        if max_pending < 1:
            raise ValueError(f"max_pending must be >= 1, got {max_pending}")
        self.max_pending = int(max_pending)
        self._queue: deque[tuple[Callable[..., Any], tuple]] = deque()
        self._cond = threading.Condition()
        self._unfinished = 0
        self._error: BaseException | None = None
        self._closed = False
        self.busy_s = self.wait_s = self.cpu_s = 0.0
        self.tasks = 0
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait()
                if not self._queue:
                    return
                fn, args = self._queue.popleft()
                skip = self._error is not None
            t0, c0 = time.perf_counter(), time.thread_time()
            err = None
            if not skip:
                try:
                    fn(*args)
                except BaseException as exc:  # noqa: BLE001 - handed to the submitting thread
                    err = exc
            with self._cond:
                self.busy_s += time.perf_counter() - t0
                self.cpu_s += time.thread_time() - c0
                self.tasks += not skip
                if err is not None and self._error is None:
                    self._error = err
                self._unfinished -= 1
                self._cond.notify_all()

    def _wait(self, until: Callable[[], bool]) -> None:
        t0 = time.perf_counter()
        with self._cond:
            while not until():
                self._cond.wait()
            err = self._error
        self.wait_s += time.perf_counter() - t0
        if err is not None:
            raise err

    def submit(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue ``fn(*args)``; waits while ``max_pending`` tasks are unfinished. Raises the error
        of an earlier task (nothing is queued then)."""
        if self._closed:
            raise RuntimeError("WriteBehind is closed")
        self._wait(lambda: self._error is not None or self._unfinished < self.max_pending)
        with self._cond:
            self._queue.append((fn, args))
            self._unfinished += 1
            self._cond.notify_all()

    def flush(self) -> None:
        """Wait until every submitted task has finished; raise the first task error, if any."""
        self._wait(lambda: self._unfinished == 0)

    def close(self) -> None:
        """Finish the queued tasks (skipped after an error) and stop the thread; does not raise
        the task error (call :meth:`flush` first for that)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join()
