"""The RVE job broker: a pure state machine and the ZeroMQ loop around it.

* :mod:`~femdem_protocol.broker.state`: ``handle(state, event) -> (state, actions)``, no sockets,
  no clock (:class:`BrokerState`, :class:`BrokerConfig`, the events and actions);
* :mod:`~femdem_protocol.broker.loop`: :class:`Broker`, two ROUTER sockets around the state machine,
  embedded in a thread (:meth:`Broker.start`) or standalone (:func:`main`: ``femdem broker`` or
  ``python -m femdem_protocol.broker``).

It lives in the protocol package, which every image carries, and needs only the protocol,
pyzmq and msgpack: the standalone broker pulls in none of the API's dependencies (FastAPI,
scipy, matplotlib) nor the macro or RVE packages.
"""

from __future__ import annotations

from .loop import Broker, BrokerStopped, limits_from_env, main
from .state import LATENCY_BUCKETS_S, BrokerConfig, BrokerState, handle

__all__ = [
    "Broker",
    "BrokerConfig",
    "BrokerState",
    "BrokerStopped",
    "LATENCY_BUCKETS_S",
    "handle",
    "limits_from_env",
    "main",
]
