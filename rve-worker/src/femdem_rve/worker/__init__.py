"""Stateless RVE worker: connects to the broker, runs jobs, writes trial snapshots to the store.

Entry point :func:`main` (``python -m femdem_rve.worker --broker tcp://HOST:PORT --store URL``,
and ``femdem worker`` of the CLI).
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import threading
from collections.abc import Sequence

import femdem_rve
from femdem_protocol import curve
from femdem_protocol.store import open_store

from .executor import JobExecutor
from .kinds import EXTRA_KINDS_ENV, PRODUCTION_KINDS, JobContext, load_kinds
from .worker import Worker
from .worker_state import WorkerConfig

__all__ = [
    "main",
    "Worker",
    "WorkerConfig",
    "JobExecutor",
    "JobContext",
    "PRODUCTION_KINDS",
    "EXTRA_KINDS_ENV",
    "load_kinds",
    "warm_up",
    "DEFAULT_HEALTH_FILE",
]

log = logging.getLogger(__name__)

#: default health file; docker-compose.yml and deploy/k8s/rve-worker.yaml check that its mtime is < 15 s old
DEFAULT_HEALTH_FILE = "/tmp/femdem-worker.alive"


def warm_up() -> None:
    """Compile the DEM kernels before the worker announces itself (``femdem_rve.warmup()`` if the
    DEM package provides it; a no-op otherwise)."""
    fn = getattr(femdem_rve, "warmup", None)
    if callable(fn):
        log.info("warming up the DEM kernels")
        fn()


def _warm_up_touching(health_file: str | None, every_s: float) -> None:
    """:func:`warm_up` while a thread keeps the health file fresh (a first, uncached numba compile
    can outlast the liveness probe's patience; the socket loop takes over once it starts)."""
    if health_file is None:
        warm_up()
        return
    done = threading.Event()

    def touch() -> None:
        while True:
            try:
                with open(health_file, "a"):
                    pass
                os.utime(health_file, None)
            except OSError as exc:
                log.warning("cannot touch health file %s: %s", health_file, exc)
            if done.wait(every_s):
                return

    t = threading.Thread(target=touch, daemon=True, name="health-during-warmup")
    t.start()
    try:
        warm_up()
    finally:
        done.set()
        t.join()


def _watch_parent(worker: Worker, parent_pid: int, period_s: float) -> None:
    """Request a graceful stop of ``worker`` once ``parent_pid`` is no longer our parent."""
    while os.getppid() == parent_pid:
        if worker.wait_stopped(period_s):
            return
    log.warning("parent process %d is gone: stopping after the running job", parent_pid)
    worker.request_stop()


def _keys(directory: str | None, name: str | None, insecure: bool):
    """This worker's CURVE keys (see :func:`main`)."""
    found = curve.resolve("client", directory=directory, insecure=insecure, name=name)
    if found is None and not (insecure or curve.is_insecure_env()):
        raise curve.CurveKeyError(
            f"no CURVE keys: pass --keys DIR (written by 'femdem keys') or set {curve.ENV_DIR}=DIR; "
            f"--insecure connects without authentication (only to a broker started with --insecure)"
        )
    if found is None:
        log.warning("connecting to the broker without CURVE authentication (--insecure)")
    return found


def main(
    broker: str,
    store: str | None,
    *,
    threads: int = 1,
    prefetch: int = 1,
    name: str | None = None,
    heartbeat_s: float = 1.0,
    liveness: int = 3,
    grace_s: float = 30.0,
    extra_kinds: Sequence[str] = (),
    warmup: bool = True,
    trial_ttl_s: float | None = 24 * 3600.0,
    health_file: str | None = DEFAULT_HEALTH_FILE,
    result_delay_s: float = 0.005,
    write_behind: bool = False,
    parent_pid: int | None = None,
    keys: str | None = None,
    key_name: str | None = None,
    insecure: bool = False,
) -> int:
    """Run one worker until SIGTERM/SIGINT, then hand back unstarted jobs and finish running ones.

    Parameters
    ----------
    broker : broker backend endpoint (``tcp://HOST:PORT``).
    store : snapshot store URL (``redis://HOST:PORT/0`` or ``local:/path``), or None.
    threads, prefetch : compute threads and extra queued jobs (credits = threads + prefetch).
    heartbeat_s, liveness : heartbeat interval [s] and missed intervals before reconnecting.
    grace_s : time a stop waits for the running jobs [s].
    extra_kinds : test-only job-kind modules (see :mod:`femdem_rve.worker.kinds`).
    trial_ttl_s : expiry of trial snapshots in stores that support it (Redis) [s]; None: never.
    health_file : file touched every heartbeat while the worker runs (the container liveness
        probe checks its age); None or "": none.
    result_delay_s : longest wait of a finished job's result while more jobs are queued [s] (see
        :class:`Worker`); 0: every result is sent at once.
    write_behind : trial snapshots written by a writer thread, each result sent after its write
        (:class:`Worker`); False (default): by the compute thread before it sends the result.
    parent_pid : stop as on SIGTERM once the worker's parent process is no longer this pid (it
        died; checked every ``heartbeat_s``): local workers of a killed driver do not live on,
        reconnecting to its broker forever. None: no watch.
    keys, key_name, insecure : CURVE key directory (``femdem keys``) and the name of this worker's
        keypair in it (default ``client``); without them the keys come from the environment
        (:func:`femdem_protocol.curve.resolve`). No keys at all is an error unless ``insecure``
        (or ``FEMDEM_INSECURE=1``) asks for plain TCP: raises
        :class:`~femdem_protocol.curve.CurveKeyError` (after the store was opened).

    Returns the process exit code (0 after a graceful stop).
    """
    if warmup:
        _warm_up_touching(health_file or None, heartbeat_s)
    opened = open_store(store) if isinstance(store, str) else store  # before the keys: a bad store is named first
    config = WorkerConfig(
        broker,
        name=name,
        threads=threads,
        prefetch=prefetch,
        heartbeat_s=heartbeat_s,
        liveness=liveness,
        grace_s=grace_s,
        extra_kinds=tuple(extra_kinds),
        trial_ttl_s=trial_ttl_s,
        health_file=health_file or None,
        result_delay_s=result_delay_s,
        write_behind=write_behind,
        curve=_keys(keys, key_name, insecure),
    )
    worker = Worker(config, opened)

    def _stop(signum: int, _frame: object) -> None:
        log.info("signal %d: stopping after the running job", signum)
        worker.request_stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    if parent_pid is not None:
        threading.Thread(
            target=_watch_parent, args=(worker, parent_pid, heartbeat_s), daemon=True, name="parent-watch"
        ).start()
    log.info("worker %s: broker %s, store %s, kinds %s", worker.name, broker, store, sorted(worker.kinds))
    # the objects that exist now (modules, compiled numba kernels: ~400 000) leave the collector's
    # reach: a full collection over them takes 0.2-2 s on this host and would stall a job now and then
    gc.freeze()
    worker.run()
    return 0
