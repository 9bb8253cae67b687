"""``femdem serve``: the API and dashboard in one uvicorn process."""

from __future__ import annotations

import logging
from pathlib import Path

import uvicorn

from .config import Settings
from .deps import MetricsSource, WorkersSource
from .executor import Executor
from .main import create_app

__all__ = ["serve", "run_uvicorn"]

log = logging.getLogger(__name__)


def run_uvicorn(settings: Settings, executor: Executor | None = None, workers_source: WorkersSource | None = None,
                metrics_source: MetricsSource | None = None) -> int:
    """Serve ``create_app(settings, ...)`` on ``settings.host:settings.port`` until stopped; returns 0."""
    app = create_app(settings, executor=executor, workers_source=workers_source, metrics_source=metrics_source)
    if settings.host not in ("127.0.0.1", "::1", "localhost") and settings.token is None:
        log.warning("serving on %s without a token: anyone who reaches it can start and cancel runs "
                    "(set FEMDEM_API_TOKEN)", settings.host)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="info",
                            timeout_graceful_shutdown=10, proxy_headers=False)
    uvicorn.Server(config).run()
    return 0


def serve(host: str = "127.0.0.1", port: int = 8000, data: Path = Path("out/api"), workers: int = -1,
          store: str = "", broker: str = "tcp://127.0.0.1:5555") -> int:
    """Serve the API and the dashboard (``/ui``) with the real executor; returns the exit status.

    Parameters
    ----------
    host, port : where to listen (loopback by default)
    data : folder of the run database and of every run's output
    workers : local RVE worker processes the executor starts (-1: its default, 0: none)
    store, broker : snapshot store URL and broker URL handed to the executor

    Other settings (``FEMDEM_API_TOKEN``, ``FEMDEM_API_MAX_REQUEST_BYTES``, ...) come from the environment.
    """
    settings = Settings(host=host, port=port, data_dir=Path(data), workers=workers, store_url=store,
                        broker_url=broker)
    return run_uvicorn(settings)
