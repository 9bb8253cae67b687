"""A broker loop that dies is restarted on the same sockets and state; one that keeps dying takes
readiness with it (``/readyz`` 503, ``/v1/workers`` 503). Faults are injected into the loop's own
step (the Tick handling, outside the per-message error handling), on a real broker thread with a
real worker process. Also: rejections are logged at most once per peer and interval."""
from __future__ import annotations

import logging

import numpy as np
import pytest
from fastapi.testclient import TestClient

from femdem_macro.api.broker_sources import broker_metrics_source, broker_workers_source
from femdem_macro.api.config import Settings
from femdem_macro.api.main import create_app
from femdem_macro.service import BrokerClient, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig, BrokerStopped
from femdem_protocol.broker.state import Tick
from femdem_protocol.messages import Job
from femdem_protocol.peer_log import PeerLog

from run_helpers import wait_until

pytestmark = pytest.mark.timeout(120)

HB = 0.2
CFG = BrokerConfig(heartbeat_s=HB)


class InjectedFault(RuntimeError):
    pass


def _fail_ticks(broker: Broker, times: int | None) -> dict:
    """Make the broker's next ``times`` Ticks (None: every Tick) raise inside its loop."""
    real = broker._apply
    count = {"raised": 0}

    def apply(event):
        if isinstance(event, Tick) and (times is None or count["raised"] < times):
            count["raised"] += 1
            raise InjectedFault(f"injected fault {count['raised']}")
        return real(event)

    broker._apply = apply  # instance attribute: the loop looks it up on every call
    return count


def test_loop_restarts_after_a_fault_and_keeps_its_jobs_and_workers():
    with Broker(config=CFG) as broker, LocalPool(1, broker.backend_url, None,
                                                 worker_args=["--heartbeat-s", str(HB), "--no-warmup"]):
        broker.wait_for_workers(1, 60)
        count = _fail_ticks(broker, 1)
        wait_until(lambda: broker.stats().get("loop_restarts", 0) == 1, 30, "one loop restart")
        assert count["raised"] == 1 and broker.alive
        assert broker.worker_count() == 1  # same state: the worker did not need to register again
        with BrokerClient(broker.frontend_url, heartbeat_s=HB) as client:
            results = client.map([Job(kind="noop", dF=np.full((1, 2, 2), float(i))) for i in range(6)], timeout_s=60)
        assert [r.P[0, 0, 0] for r in results] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        assert broker.stats()["workers_registered"] == 1


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # raised on purpose
def test_a_loop_that_keeps_dying_makes_readyz_503(tmp_path):
    broker = Broker(config=CFG, max_restarts=2, restart_window_s=600.0).start()
    app = create_app(Settings(data_dir=tmp_path / "data"), workers_source=broker_workers_source(broker),
                     metrics_source=broker_metrics_source(broker))
    try:
        with TestClient(app) as api:
            ready = api.get("/readyz")
            assert ready.status_code == 200 and ready.json()["checks"]["broker"] is True
            count = _fail_ticks(broker, None)
            wait_until(lambda: not broker.alive, 30, "the broker to give up")
            assert count["raised"] == 3 and isinstance(broker.failure, InjectedFault)
            ready = api.get("/readyz")
            assert ready.status_code == 503 and ready.json()["checks"]["broker"] is False
            assert api.get("/v1/workers").status_code == 503  # no longer lists workers of a dead broker
            with pytest.raises(BrokerStopped, match="injected fault 3"):
                broker.wait_for_workers(1, 1)
            assert api.get("/metrics").status_code == 200  # counters stay readable
    finally:
        broker.stop()


def test_peer_log_is_rate_limited_per_peer(caplog):
    now = {"t": 0.0}
    plog = PeerLog(logging.getLogger("test.peer_log"), every_s=60.0, max_peers=2, clock=lambda: now["t"])
    with caplog.at_level(logging.WARNING, logger="test.peer_log"):
        assert [plog.warn(b"a", "bad from %r", b"a") for _ in range(1000)].count(True) == 1
        assert plog.warn(b"b", "bad from %r", b"b")
        now["t"] = 61.0
        assert plog.warn(b"a", "bad from %r", b"a")
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3 and "999 more from this peer suppressed" in lines[2]
    for peer in (b"c", b"d", b"e"):  # bounded memory: the oldest peers are forgotten
        plog.warn(peer, "x")
    assert len(plog._peers) == 2
    # a new identity for every message: at most `burst` lines per interval in all
    flood = PeerLog(logging.getLogger("test.peer_log"), every_s=60.0, burst=5, clock=lambda: now["t"])
    assert sum(flood.warn(i, "x") for i in range(10_000)) == 5 and len(flood._peers) <= 1024
