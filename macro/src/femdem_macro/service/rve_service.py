"""``ServiceBackend``: the RVE backend of ``femdem run --workers N`` and of runs under ``femdem serve``.

Either it connects to a broker that is already running in this process (``broker=``, the broker of
``femdem serve``, found by :func:`~femdem_macro.service.shared.shared_broker`), or it starts a broker in this process, N local worker processes (``python -m femdem_rve.worker``) that
share the run's snapshot store, and routes every batch of RVE requests through
:class:`~femdem_macro.service.rve_backend.ServiceRveBackend`. With ``broker_url`` bound on a public
interface (``tcp://0.0.0.0:5556``) workers on other hosts can join (``femdem worker --broker
tcp://THIS_HOST:5556 --store redis://...``; the store must then be shared, i.e. Redis).
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np

from femdem_protocol.store import SnapshotStore

from femdem_protocol.broker import Broker
from .client import BrokerClient
from .embedded import EmbeddedService
from .rve_backend import ServiceRveBackend

__all__ = ["ServiceBackend"]


def _params_dict(params: Any) -> dict[str, Any]:
    if isinstance(params, dict):
        return dict(params)
    from femdem_rve.from_scene import params_to_dict

    return params_to_dict(params)


class ServiceBackend:
    """RVE backend on the embedded worker service.

    Parameters
    ----------
    store : the run's snapshot store (used for commits).
    store_url : URL of the same store, passed to the workers.
    params : DemParams (or its plain dict).
    run : run id.
    workers : local worker processes (``<= 0``: one per core).
    broker_url : backend endpoint to bind for the workers (default: a free loopback port).
    broker : a running :class:`~femdem_protocol.broker.Broker` to use instead of starting one;
        its workers are whoever registered (``workers`` is then ignored) and close() leaves it running.
    cancel : the run's :class:`threading.Event`; set, a batch's open jobs are cancelled (running DEM
        jobs stop between batches of steps on their workers) and ``run`` raises ``RunCancelled``.
    """

    def __init__(self, store: SnapshotStore, store_url: str, params: Any, run: str, *, workers: int = -1,
                 broker_url: str = "", worker_args: tuple[str, ...] = (), timeout_s: float = 600.0,
                 ready_timeout_s: float = 600.0, broker: Broker | None = None, cancel: Any = None) -> None:
        self.store = store
        self._shared = broker
        if broker is not None:
            self._service = None
            self._client = BrokerClient(broker.frontend_url)
            self.n_workers = max(1, broker.worker_count())
        else:
            self.n_workers = workers if workers > 0 else (os.cpu_count() or 1)
            self._service = EmbeddedService(self.n_workers, store_url, backend=broker_url or "tcp://127.0.0.1:*",
                                            worker_args=worker_args, ready_timeout_s=ready_timeout_s).__enter__()
            self._client = self._service.client
        self._backend = ServiceRveBackend(self._client, store, run, _params_dict(params), timeout_s=timeout_s,
                                          n_workers=self.n_workers, cancel=cancel)

    @property
    def broker(self) -> Broker:
        """The running :class:`~femdem_protocol.broker.Broker` (for metrics)."""
        return self._shared if self._shared is not None else self._service.broker

    def run(self, requests: list) -> list:
        """Run a batch of RVE requests on the workers (in order)."""
        replies = self._backend.run(requests)
        for r in replies:
            r.info.pop("tangent", None)  # already in r.tangent
            if r.tangent is not None:
                r.tangent = np.asarray(r.tangent)
        return replies

    def commit(self, step: int, keys: dict[int, str]) -> None:
        """Commit the Gauss points' trial keys of ``step`` atomically."""
        self._backend.commit(step, keys)

    def close(self) -> None:
        """Stop the workers and the broker (a shared broker keeps running), close the store."""
        if self._service is not None:
            self._service.__exit__(None, None, None)
        else:
            self._client.close()
        self.store.close()
