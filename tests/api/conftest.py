"""Fixtures of the API tests: an app with the slow test executor, and its client."""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

sys.path.insert(0, str(Path(__file__).resolve().parent))

from api_test_executor import SlowExecutor  # noqa: E402
from api_test_helpers import PLATE  # noqa: E402
from femdem_macro.api.config import Settings  # noqa: E402
from femdem_macro.api.main import create_app  # noqa: E402



@pytest.fixture
def plate_scene() -> dict:
    """The elastic plate example as a dict (a valid scene)."""
    return tomllib.loads(PLATE.read_text())


@pytest.fixture
def make_client(tmp_path: Path) -> Iterator[Callable[..., TestClient]]:
    """Factory of started TestClients on one data folder (closed at the end)."""
    clients: list[TestClient] = []

    def make(executor: SlowExecutor | None = None, **settings) -> TestClient:
        settings.setdefault("data_dir", tmp_path / "data")
        settings.setdefault("sse_poll_s", 0.02)
        app = create_app(Settings(**settings), executor=executor or SlowExecutor(steps=10, delay_s=0.01),
                         workers_source=lambda: [{"name": "w1", "capacity": 2}],
                         metrics_source=lambda: {"jobs_total": {"done": 12, "failed": 1}, "queue_depth": 2,
                                                 "job_latency_seconds": {"count": 13, "sum": 1.3}, "dispatched": 14})
        client = TestClient(app)
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in reversed(clients):
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client) -> TestClient:
    """A client of an app whose executor takes 10 steps of 10 ms."""
    return make_client()
