"""Backends that run batches of RVE jobs for :class:`~femdem_macro.materials.rve.RveMaterial`.

``InProcessBackend`` runs them one after another in this process (``--workers 0``: debugging,
tests, and the reference the distributed service must reproduce bit for bit).
``WriteBehindCommit`` wraps a backend so that its commits run in the background, in order with
the run's other durability writes (:mod:`femdem_macro.write_behind`).
"""

from __future__ import annotations

import time

import numpy as np

from femdem_protocol.store import SnapshotStore

from .materials.rve import RveReply, RveRequest

__all__ = ["InProcessBackend", "WriteBehindCommit"]


class InProcessBackend:
    """Run RVE jobs sequentially in this process against a snapshot store.

    Parameters
    ----------
    store : SnapshotStore
    params : femdem_rve.params.DemParams
    run : str
        Run id (the store's namespace).
    """

    n_workers = 1

    def __init__(self, store: SnapshotStore, params, run: str, cancel=None):
        from femdem_rve.engine import StepsCancelled
        from femdem_rve.job import run_job
        from femdem_rve.snapshot import decode

        self.store, self.params, self.run_id = store, params, run
        self._run_job, self._decode = run_job, decode
        self._cancelled = StepsCancelled
        # a set cancel event stops the DEM loop between batches of steps
        self._should_stop = cancel.is_set if cancel is not None else None

    def run(self, requests: list[RveRequest]) -> list[RveReply]:
        out = []
        cache: dict = {}
        for req in requests:
            t0 = time.perf_counter()
            blob = cache.get(req.in_key)
            if blob is None:  # decoded once per batch: the base and perturbed runs share it
                blob = cache[req.in_key] = self._decode(self.store.get(req.in_key))
            t1 = time.perf_counter()
            try:
                P, new, info = self._run_job(blob, req.dF, self.params, tangent=req.tangent,
                                             substeps_like=getattr(req, "substeps_like", None),
                                             snapshot_out=req.out_key is not None, should_stop=self._should_stop)
            except self._cancelled as exc:
                from .runner import RunCancelled

                raise RunCancelled(f"cancelled during an RVE run: {exc}") from None
            t2 = time.perf_counter()
            if req.out_key is not None:
                self.store.put(req.out_key, new)
            info["store_s"] = (t1 - t0) + (time.perf_counter() - t2)
            tangent = np.asarray(info.pop("tangent")) if "tangent" in info else None
            out.append(RveReply(np.asarray(P), req.out_key, bool(info.get("converged", True)), tangent, info))
        return out

    def commit(self, step: int, keys: dict[int, str]) -> None:
        self.store.commit(self.run_id, keys, step)
        self.store.collect_trials(self.run_id, step)

    def close(self) -> None:
        self.store.close()


class WriteBehindCommit:
    """An RVE backend whose ``commit`` runs on a :class:`~femdem_macro.write_behind.WriteBehind`
    (in order with the run's other durability writes, beside the next step's jobs).

    The next step's jobs read the committed trial snapshots, which exist as soon as the jobs that
    wrote them answered; the commit makes them durable and the pointers atomic. Everything else
    (``run``, ``store``, ``n_workers``, ``broker``, ``close``) is the wrapped backend's.
    """

    def __init__(self, backend, writer):
        self.backend, self.writer = backend, writer

    def run(self, requests: list[RveRequest]) -> list[RveReply]:
        return self.backend.run(requests)

    def commit(self, step: int, keys: dict[int, str]) -> None:
        self.writer.submit(self.backend.commit, step, dict(keys))

    def __getattr__(self, name: str):
        return getattr(self.backend, name)
