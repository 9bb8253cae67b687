"""The embedded default: broker thread + N local worker processes + a client, in one call.

Usage::

    with EmbeddedService(n_workers=2, store_url="local:out/store") as svc:
        results = svc.client.map(jobs)
        svc.store.commit(run, pointers, step)

The broker's frontend is ``inproc://`` (the client lives in the same process), its backend a
loopback TCP port (or ``backend``), to which the worker processes connect; remote workers may join
too when ``backend`` binds a public interface (``tcp://0.0.0.0:5556``).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Sequence

from femdem_protocol import curve as zcurve
from femdem_protocol.broker import Broker, BrokerConfig, limits_from_env
from femdem_protocol.store import SnapshotStore, open_store

from .client import BrokerClient
from .local_pool import LocalPool

__all__ = ["EmbeddedService"]


def _limits() -> dict:
    limits = limits_from_env()
    limits.pop("max_capacity")  # part of BrokerConfig
    return limits


class EmbeddedService:
    """Broker, worker pool, client and store for a single-host run.

    Parameters
    ----------
    n_workers : local worker processes (default: the number of cores).
    store_url : snapshot store shared with the workers.
    backend : endpoint the workers connect to.
    config : broker configuration.
    worker_args : extra ``python -m femdem_rve.worker`` arguments.
    ready_timeout_s : how long to wait for the workers to warm up and register [s].
    curve : CURVE keys of the backend port; ``"auto"`` (default): the configured ones
        (``FEMDEM_KEYS_DIR``, ...: remote workers holding them may join) or else fresh ephemeral keys
        that only the local workers get; None (or ``FEMDEM_INSECURE=1`` with ``"auto"``): no
        authentication.
    """

    def __init__(
        self,
        n_workers: int | None = None,
        store_url: str = "local:out/store",
        *,
        backend: str = "tcp://127.0.0.1:*",
        config: BrokerConfig | None = None,
        worker_args: Sequence[str] = (),
        ready_timeout_s: float = 300.0,
        curve="auto",
    ) -> None:
        self.n_workers = n_workers if n_workers is not None else (os.cpu_count() or 1)
        self.store_url = store_url
        self.backend = backend
        self.config = config
        self.worker_args = list(worker_args)
        self.ready_timeout_s = ready_timeout_s
        if curve == "auto":
            curve, _ = zcurve.resolve_broker()
        self.curve = curve
        self.broker: Broker | None = None
        self.pool: LocalPool | None = None
        self.client: BrokerClient | None = None
        self.store: SnapshotStore | None = None

    def __enter__(self) -> EmbeddedService:
        self.store = open_store(self.store_url)
        self.broker = Broker(
            f"inproc://femdem-broker-{uuid.uuid4().hex}", self.backend, self.config, curve=self.curve, **_limits()
        ).start()
        try:
            self.pool = LocalPool(
                self.n_workers,
                self.broker.backend_url,
                self.store_url,
                worker_args=self.worker_args,
                respawn=True,
                curve=self.curve,
            ).start()
            self.broker.wait_for_workers(self.n_workers, self.ready_timeout_s)
            self.client = BrokerClient(self.broker.frontend_url)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.pool is not None:
            self.pool.stop()
        if self.broker is not None:
            self.broker.stop()
        if self.store is not None:
            self.store.close()
