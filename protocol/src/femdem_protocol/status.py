"""Status values of jobs and runs, as ``str`` enums so they travel and print as plain text."""
from __future__ import annotations

from enum import StrEnum

__all__ = ["JobStatus", "RunStatus"]


class JobStatus(StrEnum):
    """Life cycle of one RVE job inside the broker."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class RunStatus(StrEnum):
    """Life cycle of one two-scale run."""

    CREATED = "created"
    RUNNING = "running"
    COMPLETED = "completed"
    FAILED = "failed"
    CANCELLED = "cancelled"
