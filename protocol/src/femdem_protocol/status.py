"""Status values of jobs and runs, as ``str`` enums so they travel and print as plain text."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["JobStatus", "RunState"]


class JobStatus(StrEnum):
    """Life cycle of one RVE job inside the broker."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class RunState(StrEnum):
    """Life cycle of one run (of the API, and of anything that reports a run's state).

    ``queued`` → ``running`` → ``completed`` | ``stopped`` | ``failed`` | ``cancelled``:
    ``completed`` only when the loading program finished; ``stopped`` when the run ended early on its
    own (the step fell below the smallest increment, an inverted element, ...: the reason is in
    ``stop_reason``, results up to the last converged step are kept); ``failed`` when the executor
    raised. A run that was running when the API process died becomes ``interrupted`` at the next
    start and may be resumed.
    """

    QUEUED = "queued"
    RUNNING = "running"
    COMPLETED = "completed"
    STOPPED = "stopped"
    FAILED = "failed"
    CANCELLED = "cancelled"
    INTERRUPTED = "interrupted"
