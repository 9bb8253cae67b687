"""The broker adapters feed /metrics and /v1/workers from a broker's public counters."""

from __future__ import annotations

from femdem_macro.api.broker_sources import broker_metrics_source, broker_workers_source
from femdem_macro.api.metrics import render_metrics


class FakeBroker:
    def stats(self) -> dict[str, int]:
        return {"done": 40, "failed_timeout": 2, "failed_error": 1, "dispatched": 45, "submitted": 46}

    def worker_count(self) -> int:
        return 3


def test_metrics_from_broker_counters() -> None:
    numbers = broker_metrics_source(FakeBroker())()
    assert numbers["jobs_total"] == {"done": 40, "failed": 3} and numbers["workers"] == 3
    text = render_metrics({"running": 1}, {}, 0, numbers, None)
    assert 'femdem_jobs_total{status="failed"} 3' in text and "femdem_workers 3" in text
    assert "femdem_broker_dispatched 45" in text and "femdem_broker_failed_timeout" not in text


def test_workers_from_broker() -> None:
    assert broker_workers_source(FakeBroker())() == [{"name": "worker-1"}, {"name": "worker-2"}, {"name": "worker-3"}]

    class WithList(FakeBroker):
        def workers(self) -> list[dict]:
            return [{"name": "rve-a", "capacity": 4}]

    assert broker_workers_source(WithList())() == [{"name": "rve-a", "capacity": 4}]
