"""The in-process :class:`~femdem_protocol.rve_engine.RveBackend` of the RVE material.

``InProcessBackend`` runs the jobs one after another in this process on the RVE engine found
through the entry points (``--workers 0``: debugging, tests, and the reference the distributed
service, :class:`~femdem_macro.service.rve_backend.ServiceBackend`, must reproduce bit for bit).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from femdem_protocol.messages import Job, Result
from femdem_protocol.runs import RunCancelled
from femdem_protocol.rve_engine import RveCancelled, RveEngine, load_engine
from femdem_protocol.store import SnapshotStore

__all__ = ["InProcessBackend"]


class InProcessBackend:
    """Run RVE jobs sequentially in this process against a snapshot store.

    Parameters
    ----------
    store : SnapshotStore
    run : str
        Run id (the store's namespace).
    engine : RveEngine or None
        The engine the jobs run on (None: :func:`~femdem_protocol.rve_engine.load_engine`'s ``dem``).
    cancel : threading.Event or None
        Set, the running job stops between batches of DEM steps and :meth:`run` raises ``RunCancelled``.
    """

    n_workers = 1

    def __init__(self, store: SnapshotStore, run: str, engine: RveEngine | None = None, cancel=None):
        self.store, self.run_id = store, run
        self.engine = engine if engine is not None else load_engine("dem")
        self._should_stop: Callable[[], bool] | None = cancel.is_set if cancel is not None else None

    def run(self, jobs: list[Job]) -> list[Result]:
        """One :class:`Result` per job, in order; ``info["store_s"]``: the job's store time [s]."""
        out = []
        loaded: dict[str, object] = {}
        for job in jobs:
            t0 = time.perf_counter()
            key = _key(job, job.snapshot_key, "snapshot_key")
            state = loaded.get(key)
            if state is None:  # decoded once per batch: the iteration's jobs of a point share it
                state = loaded[key] = self.engine.load(self.store.get(key))
            t1 = time.perf_counter()
            try:
                result, snapshot = self.engine.run(job, state, should_stop=self._should_stop)
            except RveCancelled as exc:
                raise RunCancelled(f"cancelled during an RVE run: {exc}") from None
            t2 = time.perf_counter()
            if snapshot is not None:
                self.store.put(_key(job, job.trial_key, "trial_key"), snapshot)
            result.info["store_s"] = (t1 - t0) + (time.perf_counter() - t2)
            out.append(result)
        return out

    def commit(self, step: int, keys: dict[int, str]) -> None:
        """Commit the Gauss points' trial keys of ``step`` atomically; collect the step's other trials."""
        self.store.commit(self.run_id, keys, step)
        self.store.collect_trials(self.run_id, step)

    def close(self) -> None:
        self.store.close()


def _key(job: Job, key: str | None, name: str) -> str:
    """The store key ``job.<name>`` (ValueError if it is None: an in-process job reads its input
    snapshot from the store and writes its trial snapshot there)."""
    if key is None:
        raise ValueError(f"job {job.id!r} has no {name}")
    return key
