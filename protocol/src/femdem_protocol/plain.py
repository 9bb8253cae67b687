"""Plain Python values from numpy-bearing structures, for JSON and msgpack.

One conversion for everything femdem writes: run records, results files, events of the REST API,
hard-case reports and the ``info`` maps of RVE job results.
"""
from __future__ import annotations

from pathlib import PurePath
from typing import Any, Literal

import numpy as np

__all__ = ["json_default", "to_plain"]


def to_plain(obj: Any, *, unknown: Literal["keep", "str"] = "keep") -> Any:
    """``obj`` with numpy arrays as (nested) lists, numpy scalars as Python numbers, tuples as lists,
    mapping keys as strings and paths as strings. Other objects are returned as they are
    (``unknown="keep"``) or as ``str(obj)`` (``"str"``: for a wire format that must not fail on a
    stray object in a diagnostics map)."""
    if isinstance(obj, dict):
        return {str(k): to_plain(v, unknown=unknown) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v, unknown=unknown) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    if unknown == "keep" or obj is None or isinstance(obj, (str, int, float, bool, bytes)):
        return obj
    return str(obj)


def json_default(obj: Any) -> Any:
    """``default=`` of :func:`json.dump`: numpy arrays and scalars, paths; anything else is an error."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
