"""``femdem serve``: the API, the dashboard and the RVE broker in one uvicorn process.

Topology (docker-compose, k8s)::

    femdem serve --workers 0 --broker tcp://0.0.0.0:5555 --store redis://redis:6379/0
    femdem worker --broker tcp://api:5555 --store redis://redis:6379/0     (any number of them)

The process starts one :class:`~femdem_protocol.broker.Broker`: its worker endpoint is bound
on ``--broker``, its client endpoint is in-process. Every run started through the API sends its RVE
jobs to this broker (the executor gets the broker's frontend URL as ``broker_url``, see
:mod:`femdem_macro.service.shared`), ``/v1/workers`` lists the workers registered with it and
``/metrics`` reports its jobs, job latency and queue depth. ``--workers N`` also starts N local
worker processes (0: none, the workers connect from elsewhere; -1: one per core).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import uvicorn

from .config import Settings
from .deps import MetricsSource, WorkersSource
from .executor import Executor
from .main import create_app

if TYPE_CHECKING:
    from femdem_macro.service.local_pool import LocalPool

__all__ = ["serve", "run_uvicorn", "BrokerHost"]

log = logging.getLogger(__name__)


def run_uvicorn(
    settings: Settings,
    executor: Executor | None = None,
    workers_source: WorkersSource | None = None,
    metrics_source: MetricsSource | None = None,
) -> int:
    """Serve ``create_app(settings, ...)`` on ``settings.host:settings.port`` until stopped; returns 0."""
    app = create_app(settings, executor=executor, workers_source=workers_source, metrics_source=metrics_source)
    if settings.host not in ("127.0.0.1", "::1", "localhost") and settings.token is None:
        log.warning(
            "serving on %s without a token: anyone who reaches it can start and cancel runs (set FEMDEM_API_TOKEN)",
            settings.host,
        )
    config = uvicorn.Config(
        app, host=settings.host, port=settings.port, log_level="info", timeout_graceful_shutdown=10, proxy_headers=False
    )
    uvicorn.Server(config).run()
    return 0


class BrokerHost:
    """The broker of ``femdem serve`` and its optional local worker pool.

    Parameters
    ----------
    backend : endpoint the workers connect to (bound here, e.g. ``tcp://0.0.0.0:5555``).
    store_url : snapshot store passed to the local workers (the runs use the same one).
    workers : local worker processes (0: none; < 0: one per core).
    keys, insecure : CURVE key directory of the worker port (default: the environment, see
        :func:`femdem_protocol.curve.resolve`); without any, ephemeral keys that only the local
        workers get (with ``workers=0`` nobody can connect: a warning says so); ``insecure``: none.
    """

    def __init__(
        self, backend: str, store_url: str, workers: int, *, keys: str | None = None, insecure: bool = False
    ) -> None:
        from femdem_protocol import curve as zcurve
        from femdem_protocol.broker import Broker, BrokerConfig, limits_from_env

        self.n_local = workers if workers >= 0 else (os.cpu_count() or 1)
        self.curve, ephemeral = zcurve.resolve_broker(keys, insecure=insecure)
        if ephemeral and self.n_local == 0:
            log.warning(
                "the worker port has ephemeral CURVE keys and there are no local workers: no worker "
                "can connect. Create keys with 'femdem keys --out DIR' and pass --keys DIR (or "
                "%s=DIR) here and to every worker; --insecure turns authentication off",
                zcurve.ENV_DIR,
            )
        limits: dict[str, Any] = limits_from_env()
        self.broker = Broker(
            f"inproc://femdem-serve-{uuid.uuid4().hex}",
            backend,
            BrokerConfig(max_capacity=limits.pop("max_capacity")),
            curve=self.curve,
            **limits,
        )
        self.store_url = store_url
        self.pool: LocalPool | None = None

    def __enter__(self) -> BrokerHost:
        from femdem_macro.service.local_pool import LocalPool
        from femdem_macro.service.shared import register_broker

        self.broker.start()
        register_broker(self.broker)
        if self.n_local:
            self.pool = LocalPool(
                self.n_local, self.broker.backend_url, self.store_url, respawn=True, curve=self.curve
            ).start()
        log.info(
            "broker: workers connect to %s (%d local), store %s", self.broker.backend_url, self.n_local, self.store_url
        )
        return self

    def __exit__(self, *exc: object) -> None:
        from femdem_macro.service.shared import unregister_broker

        if self.pool is not None:
            self.pool.stop()
        unregister_broker(self.broker)
        self.broker.stop()


def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    data: Path = Path("out/api"),
    workers: int = -1,
    store: str = "",
    broker: str = "tcp://127.0.0.1:5555",
    keys: str | None = None,
    insecure: bool = False,
) -> int:
    """Serve the API and the dashboard (``/ui``) with the real executor and a broker; returns the exit status.

    Parameters
    ----------
    host, port : where to listen (loopback by default)
    data : folder of the run database and of every run's output
    workers : local RVE worker processes to start (0: none, workers connect to ``broker``; -1: one per core)
    store : snapshot store URL shared by the runs and the workers (default ``local:DATA/store``;
        workers on other hosts need a shared store, i.e. Redis)
    broker : endpoint bound for the workers (``tcp://0.0.0.0:5555`` to accept remote workers)
    keys, insecure : CURVE keys of the worker port (see :class:`BrokerHost`)

    Other settings (``FEMDEM_API_TOKEN``, ``FEMDEM_API_MAX_REQUEST_BYTES``, ...) come from the environment.
    """
    from .broker_sources import broker_metrics_source, broker_workers_source

    store = store or f"local:{Path(data).resolve() / 'store'}"
    previous = _stop_on_sigterm()
    try:
        with BrokerHost(broker, store, workers, keys=keys, insecure=insecure) as host_broker:
            settings = Settings(
                host=host,
                port=port,
                data_dir=Path(data),
                workers=workers,
                store_url=store,
                broker_url=host_broker.broker.frontend_url,
            )
            return run_uvicorn(
                settings,
                workers_source=broker_workers_source(host_broker.broker),
                metrics_source=broker_metrics_source(host_broker.broker),
            )
    except (_Stopped, KeyboardInterrupt):
        # uvicorn shuts down gracefully on SIGTERM/SIGINT and then re-raises the signal; we turn it
        # into an exception so that the broker and the local workers are stopped too (no orphans)
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class _Stopped(Exception):
    """SIGTERM re-raised by uvicorn after its graceful shutdown."""


def _stop_on_sigterm():
    """Make SIGTERM raise :class:`_Stopped` (main thread only); returns the previous handler or None."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum: int, frame: object) -> None:
        raise _Stopped()

    return signal.signal(signal.SIGTERM, handler)
