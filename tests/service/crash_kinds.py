"""Test-only job kinds, loaded by workers through FEMDEM_WORKER_EXTRA_KINDS (never in production)."""
import os


def crash(job, ctx):
    """Kill the worker process at once, like a segfaulting kernel would."""
    os._exit(17)


def abort(job, ctx):
    """Die of SIGABRT, as glibc kills a process whose heap is corrupted (munmap_chunk(): invalid pointer)."""
    os.abort()


KINDS = {"crash": crash, "abort": abort}
