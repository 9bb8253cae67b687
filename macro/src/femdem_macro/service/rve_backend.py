"""The worker service as the :class:`~femdem_protocol.rve_engine.RveBackend` of the RVE material.

``ServiceBackend.run(jobs)`` scatters the jobs (one per Gauss point, ``dF`` a (k, 2, 2) stack) with
one :meth:`BrokerClient.map` and returns one :class:`~femdem_protocol.messages.Result` per job.
When there are too few Gauss points to keep every worker busy (:func:`split_jobs`), each job's k
runs travel as k one-run jobs instead (the base with the trial key, the perturbed ones loading in
the base run's sub-steps, storing nothing) and their results are joined back
(:func:`join_results`); the answers are the same bit for bit. ``commit(step, keys)`` advances the
committed pointers of every Gauss point atomically in the snapshot store and then removes the
step's uncommitted trial snapshots.

Three ways to get one: :meth:`ServiceBackend.embedded` starts a broker in this process and N local
worker processes (``python -m femdem_rve.worker``) sharing the run's store (``femdem run --workers
N``; with ``broker_url`` bound on a public interface, ``tcp://0.0.0.0:5556``, workers on other hosts
may join: ``femdem worker --broker tcp://THIS_HOST:5556 --store redis://...``);
:meth:`ServiceBackend.on_broker` connects to the broker of ``femdem serve`` already running in this
process (:func:`~femdem_macro.service.shared.shared_broker`); the constructor takes a connected
client.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from femdem_protocol import keys as K
from femdem_protocol.broker import Broker
from femdem_protocol.messages import Job, Result
from femdem_protocol.runs import RunCancelled
from femdem_protocol.store import SnapshotStore

from .client import BrokerClient, MapCancelled
from .embedded import EmbeddedService

__all__ = ["ServiceBackend", "split_jobs", "join_results", "GROUP_MIN_POINTS_PER_WORKER"]

#: keep a Gauss point's runs in one job when there are at least this many Gauss points per worker
#: (fewer: the runs of one point are spread over the workers instead)
GROUP_MIN_POINTS_PER_WORKER = 2


def split_jobs(
    jobs: Sequence[Job], n_workers: int | None, min_points_per_worker: int = GROUP_MIN_POINTS_PER_WORKER
) -> tuple[list[Job], list[list[int]]]:
    """``(jobs to send, groups)``: the jobs as they are when there are at least
    ``min_points_per_worker * n_workers`` of them (``n_workers=None``: always; 0: never), else every
    job of k runs as k one-run jobs: first the base runs of all jobs (``dF[:1]``, the trial key, the
    tangent), then for each i = 1..k-1 the i-th perturbed run of every job (``dF[i:i+1]``, loaded in
    the base run's sub-steps, no trial key). ``groups[j]`` lists the indices of job j's runs among
    the jobs sent, base first."""
    if n_workers is None or (n_workers > 0 and len(jobs) >= min_points_per_worker * n_workers):
        return list(jobs), [[j] for j in range(len(jobs))]
    sent: list[Job] = []
    groups: list[list[int]] = [[] for _ in jobs]
    for j, job in enumerate(jobs):
        groups[j].append(len(sent))
        sent.append(dataclasses.replace(job, dF=_increments(job)[:1]))
    for i in range(1, max((job.n_runs for job in jobs), default=1)):
        for j, job in enumerate(jobs):
            if i < job.n_runs:
                dF = _increments(job)
                like = job.substeps_like if job.substeps_like is not None else dF[0]
                groups[j].append(len(sent))
                sent.append(
                    dataclasses.replace(
                        job, dF=dF[i : i + 1], trial_key=None, tangent=False, substeps_like=np.array(like)
                    )
                )
    return sent, groups


def _increments(job: Job) -> np.ndarray:
    """``job.dF``, (k, 2, 2), of a job split into its runs (TypeError for a job without dF)."""
    if job.dF is None:
        raise TypeError(f"job {job.id!r} has no dF to split into runs")
    return job.dF


def join_results(job: Job, parts: Sequence[Result]) -> Result:
    """The one Result of ``job`` from the results of its runs sent as one-run jobs (base first):
    P stacked (k, 2, 2), the base run's tangent, trial key and info, the others' info as ``runs``."""
    if len(parts) == 1:
        return parts[0]
    base = parts[0]
    P = np.concatenate([np.asarray(r.P, dtype=np.float64) for r in parts])
    return dataclasses.replace(base, id=job.id, P=P, runs=[dict(r.info) for r in parts[1:]])


class ServiceBackend:
    """RVE backend running every job on the worker pool behind a broker.

    Parameters
    ----------
    client : a connected :class:`BrokerClient`.
    store : the run's snapshot store (used for commits).
    run : run id.
    n_workers : workers the jobs are spread over, for :func:`split_jobs` (None: never split a
        Gauss point's runs; 0: always).
    collect_trials : delete a step's uncommitted trial snapshots after its commit.
    cancel : the run's :class:`threading.Event`; set, a batch's open jobs are cancelled (running DEM
        jobs stop between batches of steps on their workers) and ``run`` raises ``RunCancelled``.
    """

    def __init__(
        self,
        client: BrokerClient,
        store: SnapshotStore,
        run: str,
        *,
        n_workers: int | None = None,
        collect_trials: bool = True,
        cancel: Any = None,
        service: EmbeddedService | None = None,
        broker: Broker | None = None,
    ) -> None:
        self.client, self.store, self.run_id = client, store, K.validate_run(run)
        self.n_workers = n_workers
        self.collect = collect_trials
        self.cancel = cancel
        self._service, self._shared = service, broker
        self.counters = {"jobs": 0, "map_wall_s": 0.0}

    @classmethod
    def embedded(
        cls,
        store: SnapshotStore,
        store_url: str,
        run: str,
        *,
        workers: int = -1,
        broker_url: str = "",
        worker_args: tuple[str, ...] = (),
        ready_timeout_s: float = 600.0,
        cancel: Any = None,
    ) -> ServiceBackend:
        """A broker in this process and ``workers`` local worker processes (``<= 0``: one per core)
        sharing ``store_url`` (backend bound on ``broker_url``, default a free loopback port);
        :meth:`close` stops them."""
        n = workers if workers > 0 else (os.cpu_count() or 1)
        service = EmbeddedService(
            n,
            store_url,
            backend=broker_url or "tcp://127.0.0.1:*",
            worker_args=worker_args,
            ready_timeout_s=ready_timeout_s,
        ).__enter__()
        assert service.client is not None  # __enter__ connects it
        return cls(service.client, store, run, n_workers=n, cancel=cancel, service=service)

    @classmethod
    def on_broker(cls, store: SnapshotStore, run: str, broker: Broker, *, cancel: Any = None) -> ServiceBackend:
        """A client of ``broker`` (the broker of ``femdem serve``; its workers are whoever registered);
        :meth:`close` leaves it running."""
        return cls(
            BrokerClient(broker.frontend_url),
            store,
            run,
            n_workers=max(1, broker.worker_count()),
            cancel=cancel,
            broker=broker,
        )

    @property
    def broker(self) -> Broker | None:
        """The running :class:`~femdem_protocol.broker.Broker` (for metrics), if known."""
        return self._shared if self._service is None else self._service.broker

    def run(self, jobs: list[Job]) -> list[Result]:
        """One Result per job, in order; raise :class:`~femdem_macro.service.client.JobsFailed`."""
        sent, groups = split_jobs(jobs, self.n_workers)
        t0 = time.perf_counter()
        try:
            results = self.client.map(sent, cancel=self.cancel)
        except MapCancelled as exc:
            raise RunCancelled(str(exc)) from None
        self.counters["map_wall_s"] += time.perf_counter() - t0
        self.counters["jobs"] += len(sent)
        return [join_results(job, [results[i] for i in group]) for job, group in zip(jobs, groups)]

    def commit(self, step: int, keys: dict[int, str]) -> None:
        """Atomically commit ``keys`` (gp -> trial key) as ``step``; collect the step's other trials."""
        self.store.commit(self.run_id, keys, step)
        if self.collect:
            self.store.collect_trials(self.run_id, step)

    def close(self) -> None:
        """Stop the embedded workers and broker (a shared broker keeps running), close the store."""
        if self._service is not None:
            self._service.__exit__(None, None, None)
        else:
            self.client.close()
        self.store.close()
