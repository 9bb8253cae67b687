"""Plain Python values from numpy-bearing structures, for JSON and msgpack.

One conversion for everything femdem writes: run records, results files, events of the REST API,
hard-case reports and the ``info`` maps of RVE job results.
"""

from __future__ import annotations

from pathlib import PurePath
from typing import Any, Literal

import numpy as np

__all__ = ["json_default", "to_plain"]


_SCALARS = frozenset((str, int, float, bool, bytes, type(None)))


def to_plain(obj: Any, *, unknown: Literal["keep", "str"] = "keep") -> Any:
    """``obj`` with numpy arrays as (nested) lists, numpy scalars as Python numbers, tuples as lists,
    mapping keys as strings and paths as strings. Other objects are returned as they are
    (``unknown="keep"``) or as ``str(obj)`` (``"str"``: for a wire format that must not fail on a
    stray object in a diagnostics map). Plain scalars are passed through without a call (the job
    result path converts an info map per RVE job)."""
    if unknown not in ("keep", "str"):
        raise ValueError(f"unknown: expected 'keep' or 'str', got {unknown!r}")
    return _plain(obj, unknown == "str")


def _plain(obj: Any, stringify: bool) -> Any:
    if type(obj) in _SCALARS:
        return obj
    if isinstance(obj, dict):
        return {
            k if type(k) is str else str(k): v if type(v) in _SCALARS else _plain(v, stringify) for k, v in obj.items()
        }
    if isinstance(obj, (list, tuple)):
        return [v if type(v) in _SCALARS else _plain(v, stringify) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    if not stringify or isinstance(obj, (str, int, float, bool, bytes)):  # subclasses
        return obj
    return str(obj)


def json_default(obj: Any) -> Any:
    """``default=`` of :func:`json.dump`: numpy arrays and scalars, paths; anything else is an error."""
    if isinstance(obj, (np.ndarray, np.generic, PurePath)):
        return _plain(obj, False)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
