"""Rate-limited logging of rejected messages, per peer.

A peer that sends garbage in a loop must not fill the log (nor cost a log line per message): the
first rejection from a peer is logged, then at most one line per ``every_s`` [s] saying how many
were suppressed meanwhile; and at most ``burst`` lines per ``every_s`` in all (peers that change
their identity for every message are peers too). Every rejection is still counted by the caller's
metrics.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable

__all__ = ["PeerLog"]


class PeerLog:
    """``warn(peer, fmt, *args)`` logs through ``logger`` at most once per ``every_s`` per peer.

    Parameters
    ----------
    logger : where lines go (level WARNING).
    every_s : shortest interval between two lines about one peer [s].
    max_peers : peers remembered (the oldest is forgotten first: random identities cannot grow it).
    burst : most lines per ``every_s`` over all peers.
    clock : monotonic clock [s] (injectable for tests).
    """

    def __init__(
        self,
        logger: logging.Logger,
        every_s: float = 60.0,
        max_peers: int = 1024,
        burst: int = 20,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.logger = logger
        self.every_s = every_s
        self.max_peers = max_peers
        self.burst = burst
        self.clock = clock
        self._peers: OrderedDict[Hashable, list] = OrderedDict()  # peer -> [last logged, suppressed]
        self._window = [0.0, 0, 0]  # [start, lines logged in it, lines suppressed by the burst cap]
        self.lines = 0

    def warn(self, peer: Hashable, fmt: str, *args: object) -> bool:
        """Log one rejection from ``peer`` unless one was logged less than ``every_s`` ago; True if logged."""
        now = self.clock()
        entry = self._peers.get(peer)
        if entry is not None and now - entry[0] < self.every_s:
            entry[1] += 1
            return False
        window = self._window
        if now - window[0] >= self.every_s:
            if window[2]:
                self.logger.warning(
                    "%d more rejections from other peers suppressed in the last %g s", window[2], self.every_s
                )
            window[:] = [now, 0, 0]
        if window[1] >= self.burst:
            window[2] += 1
            return False
        window[1] += 1
        suppressed = entry[1] if entry is not None else 0
        self._peers[peer] = [now, 0]
        self._peers.move_to_end(peer)
        while len(self._peers) > self.max_peers:
            self._peers.popitem(last=False)
        more = f" ({suppressed} more from this peer suppressed in the last {self.every_s:g} s)" if suppressed else ""
        self.logger.warning(fmt + "%s", *args, more)
        self.lines += 1
        return True
