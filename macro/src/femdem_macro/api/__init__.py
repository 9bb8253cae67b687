"""femdem REST API and dashboard: runs submitted over HTTP, persisted in SQLite, executed in the background.

Layout (after full-stack-fastapi-template ``backend/app/``): :mod:`.config` holds the one
:class:`~.config.Settings`, :mod:`.deps` the ``Annotated`` dependencies and the injectable callables
(executor, worker registry, metrics source), :mod:`.schemas` the public models, :mod:`.run_store`
the SQLite persistence, :mod:`.run_manager` the background scheduling, :mod:`.routes` the thin
routers combined by :func:`.main.create_app`, and :mod:`.serve` the ``femdem serve`` entry point.
"""

__all__: list[str] = []
