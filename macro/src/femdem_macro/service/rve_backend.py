"""The ZeroMQ service as an :class:`~femdem_macro.materials.rve.RveBackend` of the RVE material.

``run(requests)`` turns the :class:`~femdem_macro.materials.rve.RveRequest` batch into jobs and
scatters them with one :meth:`BrokerClient.map`: a base run (snapshot ``in_key`` -> trial
``out_key``) together with its perturbed runs (same ``in_key``, ``substeps_like`` = the base ΔF, no
``out_key``: they store nothing) becomes one ``dem-gp`` job when there are enough Gauss points to
keep every worker busy (:func:`group_requests`), else every run is its own ``dem`` job; the replies
are the same bit for bit. ``commit(step, keys)`` advances the committed pointers of every Gauss point
atomically in the snapshot store and then removes the step's uncommitted trial snapshots.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from femdem_protocol import keys as K
from femdem_protocol.messages import DEM_GP_MAX_RUNS, Job
from femdem_protocol.store import SnapshotStore

from .client import BrokerClient, MapCancelled

__all__ = ["ServiceRveBackend", "group_requests", "requests_to_jobs"]

#: group a Gauss point's runs into one ``dem-gp`` job when there are at least this many Gauss
#: points per worker (fewer: the runs of one point are spread over the workers instead)
GROUP_MIN_POINTS_PER_WORKER = 2


def group_requests(requests: list, n_workers: int | None,
                   min_points_per_worker: int = GROUP_MIN_POINTS_PER_WORKER) -> list[list[int]]:
    """Indices of ``requests`` per job: ``[base, perturbed...]`` groups, or singletons.

    A perturbed request joins the base request of the same Gauss point and ``in_key`` whose ΔF
    it names as ``substeps_like`` (bitwise), if that base stores its trial snapshot; everything else
    is a singleton. Groups are formed only when the number of base runs is at least
    ``min_points_per_worker * n_workers`` (``n_workers=None``: always; 0: never), and hold at most
    ``DEM_GP_MAX_RUNS`` (9) runs. Every index appears exactly once, bases in request order.
    """
    if n_workers == 0:
        return [[i] for i in range(len(requests))]
    bases: dict[tuple, list[int]] = {}
    for i, r in enumerate(requests):
        if r.out_key is not None and getattr(r, "substeps_like", None) is None:
            bases.setdefault((int(r.gp), r.in_key, np.asarray(r.dF, dtype=np.float64).tobytes()), [i])
    if n_workers is not None and len(bases) < min_points_per_worker * max(1, n_workers):
        return [[i] for i in range(len(requests))]
    grouped: set[int] = set()
    for i, r in enumerate(requests):
        like = getattr(r, "substeps_like", None)
        if like is None or r.out_key is not None:
            continue
        g = bases.get((int(r.gp), r.in_key, np.asarray(like, dtype=np.float64).tobytes()))
        if g is not None and len(g) < DEM_GP_MAX_RUNS:
            g.append(i)
            grouped.add(i)
    groups = {g[0]: g for g in bases.values()}
    return [groups.get(i, [i]) for i in range(len(requests)) if i not in grouped]


def requests_to_jobs(requests: list, groups: list[list[int]], *, run: str, params: Mapping[str, Any],
                     kind: str = "dem", timeout_s: float = 600.0, mode: str | None = None) -> list[Job]:
    """One job per group of :func:`group_requests`: ``dem-gp`` (ΔF stacked (k, 2, 2), the base
    first) for a group of several runs, ``kind`` for a singleton."""
    jobs = []
    for group in groups:
        req = requests[group[0]]
        step = -1
        try:
            step = K.parse_snapshot_key(req.out_key or req.in_key)[2]
        except ValueError:
            pass
        like = getattr(req, "substeps_like", None)
        job_params = {**params, "_tangent": bool(req.tangent), "_mode": mode,
                      "_substeps_like": None if like is None else np.asarray(like, dtype=float).ravel().tolist()}
        if len(group) > 1:
            dF = np.array([np.asarray(requests[i].dF, dtype=np.float64) for i in group])
            job_kind = "dem-gp"
        else:
            dF, job_kind = np.asarray(req.dF, dtype=np.float64), kind
        jobs.append(Job(kind=job_kind, run=run, gp=int(req.gp), step=step, timeout_s=timeout_s,
                        snapshot_key=req.in_key, trial_key=req.out_key, params=job_params, dF=dF))
    return jobs


def _replies(result, n: int) -> list:
    """The :class:`RveReply` of each run of a job's result (``n`` > 1: a ``dem-gp`` job). The
    job's totals (``dem_s``, ``dem_cpu_s``, ``store_s``) stay with the base run's reply."""
    from femdem_macro.materials.rve import RveReply

    info = dict(result.info)
    runs = info.pop("runs", None) if n > 1 else None
    tangent = info.get("tangent")
    replies = [RveReply(P=np.array(result.P[0] if n > 1 else result.P), out_key=result.trial_key,
                        converged=bool(info.get("converged", True)),
                        tangent=None if tangent is None else np.asarray(tangent, dtype=float), info=info)]
    if n > 1:
        if runs is None or len(runs) != n - 1 or np.shape(result.P) != (n, 2, 2):
            raise ValueError(f"dem-gp result {result.id}: expected P of shape ({n}, 2, 2) and {n - 1} "
                             f"'runs' entries, got {np.shape(result.P)} and "
                             f"{None if runs is None else len(runs)}")
        for k, run_info in enumerate(runs, 1):
            replies.append(RveReply(P=np.array(result.P[k]), out_key=None,
                                    converged=bool(run_info.get("converged", True)), info=dict(run_info)))
    return replies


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
    n_workers : workers the jobs are spread over, for :func:`group_requests` (None: always group a
        Gauss point's runs; 0: never).
    """

    def __init__(self, client: BrokerClient, store: SnapshotStore, run: str, params: Mapping[str, Any],
                 *, kind: str = "dem", timeout_s: float = 600.0, mode: str | None = None,
                 collect_trials: bool = True, n_workers: int | None = None, cancel: Any = None) -> None:
        self.client, self.store, self.run_id = client, store, K.validate_run(run)
        self.params = dict(params)
        self.kind, self.timeout_s, self.mode = kind, timeout_s, mode
        self.collect = collect_trials
        self.n_workers = n_workers
        self.cancel = cancel  # the run's threading.Event: set, a map cancels its jobs (RunCancelled)
        self.counters = {"jobs": 0, "map_wall_s": 0.0}

    def run(self, requests: list) -> list:
        """Run the requests (in order); raise :class:`~femdem_macro.service.client.JobsFailed`."""
        groups = group_requests(requests, self.n_workers if self.kind == "dem" else 0)
        jobs = requests_to_jobs(requests, groups, run=self.run_id, params=self.params, kind=self.kind,
                                timeout_s=self.timeout_s, mode=self.mode)
        t0 = time.perf_counter()
        try:
            results = self.client.map(jobs, cancel=self.cancel)
        except MapCancelled as exc:
            from ..runner import RunCancelled

            raise RunCancelled(str(exc)) from None
        self.counters["map_wall_s"] += time.perf_counter() - t0
        self.counters["jobs"] += len(jobs)
        replies: list = [None] * len(requests)
        for group, result in zip(groups, results):
            for i, reply in zip(group, _replies(result, len(group))):
                replies[i] = reply
        return replies

    def commit(self, step: int, keys: dict[int, str]) -> None:
        """Atomically commit ``keys`` (gp -> trial key) as ``step``; collect the step's other trials."""
        self.store.commit(self.run_id, keys, step)
        if self.collect:
            self.store.collect_trials(self.run_id, step)
