"""RVE job service of the macro driver: broker, driver client and a local worker pool.

* :class:`~femdem_macro.service.broker.Broker` (ROUTER/ROUTER, embedded thread or standalone)
* :class:`~femdem_macro.service.client.BrokerClient` (``map(jobs) -> results``)
* :class:`~femdem_macro.service.local_pool.LocalPool` (N ``python -m femdem_rve.worker`` processes)
* :class:`~femdem_macro.service.embedded.EmbeddedService` (all of it for a single-host run)
* :class:`~femdem_macro.service.rve_backend.ServiceRveBackend` (the RVE material's backend) and
  :class:`~femdem_macro.service.rve_service.ServiceBackend` (the same on an embedded service)
* :mod:`~femdem_macro.service.broker_state` (the pure state machine)
* :mod:`~femdem_macro.service.shared` (the broker of ``femdem serve``, found by its frontend URL)
"""
from __future__ import annotations

from .broker import Broker
from .broker_state import BrokerConfig
from .client import BrokerClient, BrokerUnavailable, JobsFailed
from .embedded import EmbeddedService
from .local_pool import LocalPool
from .rve_backend import ServiceRveBackend
from .rve_service import ServiceBackend
from .shared import register_broker, shared_broker, unregister_broker

__all__ = ["Broker", "BrokerConfig", "BrokerClient", "BrokerUnavailable", "EmbeddedService",
           "JobsFailed", "LocalPool", "ServiceBackend", "ServiceRveBackend", "register_broker", "shared_broker",
           "unregister_broker"]
