"""The API's routers, combined with their prefixes in :func:`femdem_macro.api.main.create_app`."""

from . import files, results, runs, scenes, system, ui

__all__ = ["files", "results", "runs", "scenes", "system", "ui"]
