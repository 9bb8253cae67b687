"""Spawn N local worker processes (``python -m femdem_rve.worker``) for the embedded mode and tests.

Usage::

    with Broker() as broker, LocalPool(2, broker.backend_url, "local:/tmp/store") as pool:
        broker.wait_for_workers(2)
        ...

With ``respawn=True`` a supervisor thread restarts workers that die (e.g. killed by a poison job),
with a delay of ``respawn_delay_s``; ``pool.restarts`` counts the restarts. Leaving the context sends
SIGTERM (graceful: hand back / finish), then SIGKILL after ``stop_timeout_s``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence

__all__ = ["LocalPool"]


class LocalPool:
    """N worker subprocesses connected to ``broker_url`` and sharing ``store_url``.

    Parameters
    ----------
    n : number of worker processes.
    broker_url : broker backend endpoint.
    store_url : snapshot store URL passed to every worker (or None).
    worker_args : extra command-line arguments for ``python -m femdem_rve.worker``.
    env : extra environment variables (e.g. ``FEMDEM_WORKER_EXTRA_KINDS`` in tests).
    respawn : restart workers that exit while the pool is open.
    curve : CURVE keys of the broker (its client half is handed to the workers in their
        environment, never on the command line); None: the workers connect with ``--insecure``.
    """

    def __init__(
        self,
        n: int,
        broker_url: str,
        store_url: str | None = None,
        *,
        worker_args: Sequence[str] = (),
        env: Mapping[str, str] | None = None,
        respawn: bool = False,
        respawn_delay_s: float = 0.2,
        stop_timeout_s: float = 10.0,
        curve=None,
    ) -> None:
        from femdem_protocol import curve as zcurve

        self.n = n
        self.broker_url = broker_url
        self.store_url = store_url
        self.worker_args = list(worker_args)
        self.env = {
            k: v
            for k, v in {**os.environ, **(env or {})}.items()
            if not k.startswith("FEMDEM_CURVE_") and k not in (zcurve.ENV_DIR, zcurve.ENV_INSECURE)
        }
        self.curve = curve
        if curve is not None:
            self.env.update(zcurve.to_env(curve))
        self.respawn = respawn
        self.respawn_delay_s = respawn_delay_s
        self.stop_timeout_s = stop_timeout_s
        self.processes: list[subprocess.Popen] = []
        self.restarts = 0
        self._closing = threading.Event()
        self._supervisor: threading.Thread | None = None
        self._lock = threading.Lock()

    def _command(self) -> list[str]:
        # local workers are supervised by this pool, not by a liveness probe: no health file
        # (worker_args may still pass one; the last --health-file wins)
        # --parent-pid: a worker stops by itself if this process dies without stopping it (SIGKILL,
        # a SIGTERM without a handler), instead of reconnecting to a broker that is gone forever
        # --grace-s: half the pool's stop timeout, so a worker's own stop (running jobs handed back,
        # their DEM loops stopped) ends before the pool's SIGKILL
        cmd = [
            sys.executable,
            "-m",
            "femdem_rve.worker",
            "--broker",
            self.broker_url,
            "--health-file",
            "",
            "--parent-pid",
            str(os.getpid()),
            "--grace-s",
            f"{max(0.5, 0.5 * self.stop_timeout_s):g}",
        ]
        if self.store_url:
            cmd += ["--store", self.store_url]
        if self.curve is None:
            cmd.append("--insecure")
        return cmd + self.worker_args

    def _spawn(self) -> subprocess.Popen:
        return subprocess.Popen(self._command(), env=self.env, stdin=subprocess.DEVNULL)

    def start(self) -> LocalPool:
        """Start the worker processes (and the supervisor if ``respawn``)."""
        with self._lock:
            self.processes = [self._spawn() for _ in range(self.n)]
        if self.respawn:
            self._supervisor = threading.Thread(target=self._supervise, daemon=True, name="pool-supervisor")
            self._supervisor.start()
        return self

    def _supervise(self) -> None:
        while not self._closing.wait(0.05):
            with self._lock:
                for i, p in enumerate(self.processes):
                    if p.poll() is not None and not self._closing.is_set():
                        time.sleep(self.respawn_delay_s)
                        self.processes[i] = self._spawn()
                        self.restarts += 1

    def pids(self) -> list[int]:
        """Process ids of the current workers."""
        with self._lock:
            return [p.pid for p in self.processes]

    def kill(self, i: int, sig: int = signal.SIGKILL) -> int:
        """Send ``sig`` to worker ``i``; return its pid."""
        with self._lock:
            p = self.processes[i]
        os.kill(p.pid, sig)
        return p.pid

    def stop(self) -> None:
        """SIGTERM every worker, wait ``stop_timeout_s``, then SIGKILL the rest."""
        self._closing.set()
        if self._supervisor is not None:
            self._supervisor.join(5)
        with self._lock:
            procs = list(self.processes)
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout_s
        for p in procs:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def __enter__(self) -> LocalPool:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
