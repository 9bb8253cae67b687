"""A broker shared by the runs of one process (``femdem serve``): register it, find it by URL.

``femdem serve`` starts one :class:`~femdem_protocol.broker.Broker` (its backend bound on
``--broker`` so that external ``femdem worker`` processes connect) and hands every run the broker's
*frontend* URL as ``broker_url``. :func:`shared_broker` tells the run's RVE set-up that this URL
names a broker already running in this process: the run then connects a client to it instead of
starting an embedded broker and worker pool of its own.
"""

from __future__ import annotations

import threading

from femdem_protocol.broker import Broker

__all__ = ["register_broker", "unregister_broker", "shared_broker"]

_lock = threading.Lock()
_brokers: dict[str, Broker] = {}


def register_broker(broker: Broker) -> str:
    """Make ``broker`` findable by its frontend URL; returns that URL."""
    with _lock:
        _brokers[broker.frontend_url] = broker
    return broker.frontend_url


def unregister_broker(broker: Broker) -> None:
    """Forget ``broker`` (when it stops)."""
    with _lock:
        _brokers.pop(broker.frontend_url, None)


def shared_broker(url: str) -> Broker | None:
    """The running broker of this process whose frontend is ``url``, or None."""
    if not url:
        return None
    with _lock:
        return _brokers.get(url)
