"""femdem macro scale: finite-strain total-Lagrangian plane-strain FE driver.

Subpackages: :mod:`femdem_macro.fe` (FE machinery and the driver), :mod:`femdem_macro.materials`
(the batched material interface and analytic materials).

The Python API (:mod:`femdem_macro.session`, ``docs/python-api.md``) is exported here and loaded
when first used, so that ``import femdem_macro.fe`` and the ``femdem`` command stay light (the
runner is ``run_scene``: ``femdem_macro.run`` is the module of ``femdem run``)::

    import femdem_macro as fd
    res = fd.run_scene(fd.load_scene("scenes/elastic-plate-neo-hookean.toml"), "out/plate")
"""

from importlib import import_module as _import_module
from importlib.metadata import version as _version
from typing import Any as _Any

__version__ = _version("femdem-macro")  # the repository's VERSION file, through the installed metadata

#: public name -> the module that defines it
_API = {
    "load_scene": "femdem_macro.session",
    "with_changes": "femdem_macro.session",
    "run_scene": "femdem_macro.session",
    "open_run": "femdem_macro.run_results",
    "Results": "femdem_macro.run_results",
    "GaussFields": "femdem_macro.run_results",
    "RveSnapshot": "femdem_macro.run_results",
    "DemPath": "femdem_macro.run_results",
    "RunFolderError": "femdem_macro.run_results",
    "ServiceError": "femdem_macro.rest_client",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> _Any:
    if name in _API:
        return getattr(_import_module(_API[name]), name)
    raise AttributeError(f"module 'femdem_macro' has no attribute {name!r}")
