"""Background execution of runs: a FIFO queue served by a few threads (one by default).

The queue itself lives in the database (runs in state ``queued``), so queued runs survive a
restart; this module only decides which queued run executes next and carries cancellation to
the executor through a :class:`threading.Event`.
"""

from __future__ import annotations

import logging
import queue
import threading
from typing import Any

from femdem_protocol.scene import parse_scene

from .config import Settings
from .executor import Executor, failure_summary
from .run_store import RunRecord, RunStore
from .run_views import summary_stop_reason
from .schemas import RunState
from .uploads import scene_with_run_inputs

__all__ = ["RunManager", "StateConflict"]

log = logging.getLogger(__name__)

_STOP = object()


class StateConflict(RuntimeError):
    """The run is not in a state that allows the requested operation."""

    def __init__(self, run_id: str, state: RunState, operation: str, why: str = ""):
        self.run_id = run_id
        self.state = state
        super().__init__(f"run {run_id} is {state.value}: cannot {operation} it{why}")


class RunManager:
    """Executes queued runs in background threads.

    Parameters
    ----------
    store : RunStore
        Where runs and their events are persisted.
    executor : Executor
        Runs one scene (see :class:`femdem_macro.api.executor.Executor`).
    settings : Settings
        ``max_parallel_runs`` threads are started; ``workers``, ``store_url`` and ``broker_url``
        are passed on to the executor.
    """

    def __init__(self, store: RunStore, executor: Executor, settings: Settings):
        self.store = store
        self.executor = executor
        self.settings = settings
        self._queue: queue.Queue[Any] = queue.Queue()
        self._lock = threading.Lock()
        self._cancels: dict[str, threading.Event] = {}
        self._threads: list[threading.Thread] = []
        self._shutting_down = threading.Event()

    # --- life cycle --------------------------------------------------------------------------------

    def start(self) -> list[str]:
        """Mark runs a dead process left ``running`` as ``interrupted``, queue the ``queued`` ones
        and start the execution threads; returns the ids of the interrupted runs."""
        interrupted = self.store.interrupt_running()
        for run_id in self.store.ids_in_state(RunState.QUEUED):
            self._queue.put(run_id)
        for k in range(self.settings.max_parallel_runs):
            t = threading.Thread(target=self._serve, name=f"femdem-run-{k}", daemon=True)
            t.start()
            self._threads.append(t)
        return interrupted

    def stop(self, timeout_s: float = 10.0) -> None:
        """Ask running executors to stop (their runs become ``interrupted``) and join the threads."""
        self._shutting_down.set()
        with self._lock:
            for cancel in self._cancels.values():
                cancel.set()
        for _ in self._threads:
            self._queue.put(_STOP)
        for t in self._threads:
            t.join(timeout_s)
        self._threads.clear()

    @property
    def alive(self) -> bool:
        """Whether every execution thread is running."""
        return bool(self._threads) and all(t.is_alive() for t in self._threads)

    def queue_depth(self) -> int:
        """Runs waiting for an execution thread."""
        return len(self.store.ids_in_state(RunState.QUEUED))

    # --- operations --------------------------------------------------------------------------------

    def submit(self, run_id: str) -> None:
        """Queue a run that the store holds in state ``queued``."""
        self._queue.put(run_id)

    def cancel(self, run_id: str) -> RunRecord:
        """Cancel a run: at once when queued or interrupted, at the executor's next check when running.

        Raises :class:`StateConflict` for a finished run.
        """
        with self._lock:
            if self.store.set_state(run_id, RunState.CANCELLED, expect={RunState.QUEUED, RunState.INTERRUPTED}):
                return self.store.get(run_id)
            run = self.store.get(run_id)
            cancel = self._cancels.get(run_id)
            if run.state is RunState.RUNNING and cancel is not None:
                cancel.set()
                self.store.append_event(run_id, {"type": "log", "message": "cancellation requested"})
                return self.store.get(run_id)
        raise StateConflict(run_id, run.state, "cancel")

    def resume(self, run_id: str) -> RunRecord:
        """Queue an ``interrupted`` run, or one that ``failed`` for a retryable reason (the snapshot
        store or the broker was unreachable), again; the executor is called with ``resume=True`` and
        continues from the run's last committed step."""
        run = self.store.get(run_id)
        failure = (run.summary or {}).get("failure") if run.state is RunState.FAILED else None
        retryable = isinstance(failure, dict) and failure.get("retryable") is True
        allowed = {RunState.INTERRUPTED} | ({RunState.FAILED} if retryable else set())
        if not self.store.set_state(run_id, RunState.QUEUED, expect=allowed):
            run = self.store.get(run_id)
            why = (
                ": it failed for a reason a resume would repeat (submit a corrected scene)"
                if run.state is RunState.FAILED
                else ""
            )
            raise StateConflict(run_id, run.state, "resume", why)
        self._queue.put(run_id)
        return self.store.get(run_id)

    # --- execution ---------------------------------------------------------------------------------

    def _serve(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            try:
                self._execute(item)
            except Exception:  # a bug here must not kill the thread serving the queue
                log.exception("run %s: unexpected error in the run manager", item)

    def _execute(self, run_id: str) -> None:
        cancel = threading.Event()
        with self._lock:
            if self._shutting_down.is_set():
                return
            run = self.store.get(run_id)
            resume = run.attempts > 0
            if not self.store.set_state(run_id, RunState.RUNNING, expect={RunState.QUEUED}):
                return  # cancelled while it waited, or queued twice
            self._cancels[run_id] = cancel
        try:
            state, error, summary = self._call_executor(run, cancel, resume)
        finally:
            with self._lock:
                self._cancels.pop(run_id, None)
        if state is RunState.CANCELLED and self._shutting_down.is_set():
            state, error = RunState.INTERRUPTED, "the API process was stopped while the run was executing"
        reason = summary_stop_reason(summary) if state is RunState.STOPPED else None
        self.store.set_state(run_id, state, error=error, summary=summary, reason=reason)

    def _call_executor(
        self, run: RunRecord, cancel: threading.Event, resume: bool
    ) -> tuple[RunState, str | None, dict[str, Any] | None]:
        def on_event(event: dict[str, Any]) -> None:
            if isinstance(event, dict) and event.get("type") == "state":
                # The run's state is the API's to tell: what the executor reports is kept as a log line.
                detail = f": {event['reason']}" if event.get("reason") else ""
                event = {"type": "log", "message": f"executor reports state '{event.get('state')}'{detail}"}
            try:
                self.store.append_event(run.id, event)
            except (TypeError, ValueError) as exc:  # a malformed event must not fail the run
                log.warning("run %s: event dropped: %s", run.id, exc)
                self.store.append_event(run.id, {"type": "log", "message": f"an event was dropped: {exc}"})

        try:
            submitted = scene_with_run_inputs(run.scene, run.out_dir / "inputs", self.settings.max_input_file_bytes)
            scene = parse_scene(submitted, source=f"run {run.id}", limits=self.settings.limits)
            run.out_dir.mkdir(parents=True, exist_ok=True)
            summary = self.executor(
                scene,
                run.out_dir,
                on_event=on_event,
                cancel=cancel,
                resume=resume,
                workers=self.settings.workers,
                store_url=self.settings.store_url,
                broker_url=self.settings.broker_url,
            )
        except (Exception, SystemExit) as exc:  # SystemExit: a library's sys.exit() must not end the thread
            if cancel.is_set():
                return RunState.CANCELLED, None, None
            log.exception("run %s failed", run.id)
            return RunState.FAILED, f"{type(exc).__name__}: {exc}", failure_summary(exc)
        summary = summary if isinstance(summary, dict) else {"result": summary}
        if cancel.is_set():
            return RunState.CANCELLED, None, summary
        # completed only when the loading program finished: a summary saying otherwise is a stop
        finished = summary.get("completed", True) is not False
        return (RunState.COMPLETED if finished else RunState.STOPPED), None, summary
