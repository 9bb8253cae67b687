"""The ZeroMQ service as an :class:`~femdem_macro.materials.rve.RveBackend` of the RVE material.

``run(requests)`` turns every :class:`~femdem_macro.materials.rve.RveRequest` into a ``dem`` job
(snapshot ``in_key`` -> trial ``out_key``; perturbed runs have no ``out_key`` and store nothing) and
scatters them with one :meth:`BrokerClient.map`; ``commit(step, keys)`` advances the committed
pointers of every Gauss point atomically in the snapshot store and then removes the step's
uncommitted trial snapshots.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from femdem_protocol import keys as K
from femdem_protocol.messages import Job
from femdem_protocol.store import SnapshotStore

from .client import BrokerClient

__all__ = ["ServiceRveBackend"]


class ServiceRveBackend:
    """RVE backend running every request as a job on the worker pool.

    Parameters
    ----------
    client : a connected :class:`BrokerClient`.
    store : the snapshot store the workers use (for commits).
    run : run id (job ``run`` field and key namespace).
    params : plain dict of DemParams fields (travels in every job header).
    kind : job kind (``"dem"``; ``"noop"`` in tests without DEM).
    timeout_s : per-attempt job timeout [s].
    collect_trials : delete a step's uncommitted trial snapshots after its commit.
    """

    def __init__(self, client: BrokerClient, store: SnapshotStore, run: str, params: Mapping[str, Any],
                 *, kind: str = "dem", timeout_s: float = 600.0, mode: str | None = None,
                 collect_trials: bool = True) -> None:
        self.client, self.store, self.run_id = client, store, K.validate_run(run)
        self.params = dict(params)
        self.kind, self.timeout_s, self.mode = kind, timeout_s, mode
        self.collect = collect_trials
        self.counters = {"jobs": 0, "map_wall_s": 0.0}

    def run(self, requests: list) -> list:
        """Run the requests (in order); raise :class:`~femdem_macro.service.client.JobsFailed`."""
        from femdem_macro.materials.rve import RveReply

        jobs = []
        for req in requests:
            step = -1
            try:
                step = K.parse_snapshot_key(req.out_key or req.in_key)[2]
            except ValueError:
                pass
            like = getattr(req, "substeps_like", None)
            params = {**self.params, "_tangent": bool(req.tangent), "_mode": self.mode,
                      "_substeps_like": None if like is None else np.asarray(like, dtype=float).ravel().tolist()}
            jobs.append(Job(kind=self.kind, run=self.run_id, gp=int(req.gp), step=step,
                            timeout_s=self.timeout_s, snapshot_key=req.in_key, trial_key=req.out_key,
                            params=params, dF=np.asarray(req.dF, dtype=np.float64)))
        t0 = time.perf_counter()
        results = self.client.map(jobs)
        self.counters["map_wall_s"] += time.perf_counter() - t0
        self.counters["jobs"] += len(jobs)
        replies = []
        for r in results:
            tangent = r.info.get("tangent")
            replies.append(RveReply(P=np.array(r.P), out_key=r.trial_key,
                                    converged=bool(r.info.get("converged", True)),
                                    tangent=None if tangent is None else np.asarray(tangent, dtype=float),
                                    info=dict(r.info)))
        return replies

    def commit(self, step: int, keys: dict[int, str]) -> None:
        """Atomically commit ``keys`` (gp -> trial key) as ``step``; collect the step's other trials."""
        self.store.commit(self.run_id, keys, step)
        if self.collect:
            self.store.collect_trials(self.run_id, step)
