"""RVE job service of the macro driver: driver client, a local worker pool and the embedded service.

The broker itself (:class:`~femdem_protocol.broker.Broker`, its pure state machine
:mod:`~femdem_protocol.broker.state`) lives in the protocol package, so that it runs alone
without the API's dependencies.

* :class:`~femdem_macro.service.client.BrokerClient` (``map(jobs) -> results``)
* :class:`~femdem_macro.service.local_pool.LocalPool` (N ``python -m femdem_rve.worker`` processes)
* :class:`~femdem_macro.service.embedded.EmbeddedService` (all of it for a single-host run)
* :class:`~femdem_macro.service.rve_backend.ServiceBackend` (the RVE material's backend on the
  service: an embedded broker + N local workers, the broker of ``femdem serve``, or any client)
* :mod:`~femdem_macro.service.shared` (the broker of ``femdem serve``, found by its frontend URL)
"""

from __future__ import annotations

from .client import BrokerClient, BrokerUnavailable, JobsFailed
from .embedded import EmbeddedService
from .local_pool import LocalPool
from .rve_backend import ServiceBackend
from .shared import register_broker, shared_broker, unregister_broker

__all__ = [
    "BrokerClient",
    "BrokerUnavailable",
    "EmbeddedService",
    "JobsFailed",
    "LocalPool",
    "ServiceBackend",
    "register_broker",
    "shared_broker",
    "unregister_broker",
]
