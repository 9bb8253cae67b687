"""The application factory: settings, storage and the injectable callables wired into one FastAPI app."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from .. import __version__
from .config import Settings
from .deps import MetricsSource, WorkersSource, no_metrics, no_workers
from .errors import install_error_handlers
from .executor import Executor, default_executor
from .metrics import RequestCounters
from .middleware import BodyLimitMiddleware, RequestCountMiddleware
from .responses import install_openapi
from .routes import files, results, run_files, runs, scenes, system, ui
from .run_manager import RunManager
from .run_store import RunStore
from .uploads import UploadArea

__all__ = ["create_app", "API_PREFIX"]

API_PREFIX = "/v1"


def create_app(
    settings: Settings | None = None,
    executor: Executor | None = None,
    workers_source: WorkersSource | None = None,
    metrics_source: MetricsSource | None = None,
) -> FastAPI:
    """Build the API.

    Parameters
    ----------
    settings : Settings, optional
        Defaults to ``Settings()`` (environment variables ``FEMDEM_API_*``).
    executor : Executor, optional
        Runs one scene; defaults to ``femdem_macro.runner.execute`` (imported when a run starts).
    workers_source : callable, optional
        ``() -> list[dict]``: the broker's registered workers (none by default).
    metrics_source : callable, optional
        ``() -> dict``: the broker's numbers for ``/metrics`` (see :mod:`femdem_macro.api.deps`).

    The run database is opened here; the execution threads start with the app's lifespan (runs
    left ``running`` by a dead process become ``interrupted`` then) and stop with it (runs still
    executing become ``interrupted``).
    """
    settings = settings or Settings()
    store = RunStore(settings.db_path, settings.runs_dir)
    manager = RunManager(store, executor or default_executor, settings)
    counters = RequestCounters()

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        manager.start()
        try:
            yield
        finally:
            manager.stop()

    app = FastAPI(
        title="femdem",
        version=__version__,
        lifespan=lifespan,
        description="Two-scale FEM×DEM runs: submit scenes, follow their progress, read their results.",
    )
    app.state.settings = settings
    app.state.run_store = store
    app.state.run_manager = manager
    app.state.workers_source = workers_source or no_workers
    app.state.metrics_source = metrics_source or no_metrics
    app.state.request_counters = counters
    app.state.uploads = UploadArea(settings.uploads_dir, settings.max_input_file_bytes, settings.max_upload_total_bytes)

    install_error_handlers(app)
    app.include_router(runs.router, prefix=f"{API_PREFIX}/runs", tags=["runs"])
    app.include_router(results.router, prefix=f"{API_PREFIX}/runs", tags=["results"])
    app.include_router(run_files.router, prefix=f"{API_PREFIX}/runs", tags=["results"])
    app.include_router(scenes.router, prefix=f"{API_PREFIX}/scenes", tags=["scenes"])
    app.include_router(files.router, prefix=f"{API_PREFIX}/files", tags=["files"])
    app.include_router(system.router, prefix=API_PREFIX, tags=["service"])
    app.include_router(system.probes, tags=["probes"])
    app.include_router(ui.router, tags=["dashboard"])
    app.mount("/ui/static", StaticFiles(directory=ui.STATIC_DIR), name="static")

    # The outermost middleware is added last: count every request, including those refused for size.
    app.add_middleware(
        BodyLimitMiddleware,
        limit=settings.max_request_bytes,
        prefixes={f"{API_PREFIX}/files/": settings.max_input_file_bytes},
    )
    install_openapi(app)
    app.add_middleware(RequestCountMiddleware, counters=counters)
    return app
