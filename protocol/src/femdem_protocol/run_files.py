"""Files a run writes, written atomically: a temporary name, fsync, then a rename.

A crash or a kill never leaves a half-written ``results.json``, ``manifest.json`` or checkpoint:
a reader sees the previous file or the new one. Both the macro runner and the DEM scene runners
write through these functions.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .plain import json_default

__all__ = ["write_bytes_atomic", "write_json_atomic"]


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file (fsync-ed) and an atomic rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` via a temporary file and an atomic rename
    (:func:`write_bytes_atomic`; encoded first, so a value JSON cannot hold writes nothing).
    NaN and infinities are refused (``ValueError``): results files are strict JSON."""
    write_bytes_atomic(path, json.dumps(obj, indent=1, default=json_default, allow_nan=False).encode("utf-8"))
