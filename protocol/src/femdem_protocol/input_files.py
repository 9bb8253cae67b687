"""Files a scene names (a mesh, a packing): where they are looked for and what is refused.

Two policies, one check of the file itself:

* :func:`resolve_in_roots` — for scenes submitted to the REST API: a relative name without ``..``
  looked up in a few allowed folders (the upload area, an operator's input folder); absolute paths,
  ``..``, symbolic links that leave the folder, devices, pipes and oversized files are refused.
  Errors name the field and the name as given, never the server's folders, and do not tell a file
  that exists outside the folders from one that does not exist at all.
* :func:`resolve_local` — for ``femdem run``: the user's own files, relative names against the
  scene file's folder, absolute paths allowed; the same regular-file and size checks.

Every refusal is a :class:`~femdem_protocol.scene.SceneError` naming the field
(``material.preparation.packing_file``, ``macro.mesh.path``).
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Sequence
from pathlib import Path, PurePosixPath
from typing import Any

from .scene import FieldError, SceneError

__all__ = [
    "FILE_FIELDS",
    "DEFAULT_MAX_BYTES",
    "max_input_bytes",
    "file_fields",
    "check_relative_name",
    "resolve_in_roots",
    "resolve_local",
    "with_files",
]

FILE_FIELDS = ("material.preparation.packing_file", "macro.mesh.path")
"""Dotted scene fields that name a file."""

DEFAULT_MAX_BYTES = 64 * 1024 * 1024
"""Largest input file read, bytes (``FEMDEM_MAX_INPUT_FILE_BYTES`` raises it for the CLI)."""

_PART = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9._+-]{0,127}$")
_MAX_NAME = 512


def max_input_bytes() -> int:
    """The input-file size limit of this process: ``FEMDEM_MAX_INPUT_FILE_BYTES`` or the default."""
    raw = os.environ.get("FEMDEM_MAX_INPUT_FILE_BYTES", "").strip()
    return int(raw) if raw.isascii() and raw.isdigit() and 0 < int(raw) < 2**62 else DEFAULT_MAX_BYTES


def _get(data: Any, dotted: str) -> Any:
    for key in dotted.split("."):
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data


def file_fields(scene: dict[str, Any]) -> dict[str, str]:
    """``{dotted field: name}`` of the files a scene (as a mapping) names."""
    out = {}
    for field in FILE_FIELDS:
        value = _get(scene, field)
        if isinstance(value, str):
            out[field] = value
    return out


def with_files(scene: dict[str, Any], paths: dict[str, str]) -> dict[str, Any]:
    """A copy of ``scene`` whose file fields hold ``paths`` (``{dotted field: path}``)."""
    import copy

    out = copy.deepcopy(scene)
    for field, path in paths.items():
        *parents, last = field.split(".")
        node = out
        for key in parents:
            node = node[key]
        node[last] = path
    return out


def _refuse(field: str, message: str) -> SceneError:
    return SceneError([FieldError(field, message)])


def check_relative_name(name: str, field: str) -> PurePosixPath:
    """``name`` as a relative path of plain parts (letters, digits, ``._+-``; no ``..``, no hidden start).

    Raises :class:`SceneError` naming ``field`` otherwise.
    """
    if not name or len(name) > _MAX_NAME:
        raise _refuse(field, f"must be a file name of 1 to {_MAX_NAME} characters")
    if name.startswith(("/", "\\")) or "\\" in name or "\x00" in name:
        raise _refuse(field, "must be a name relative to the input folders (absolute paths are not accepted)")
    parts = name.split("/")
    if any(p in ("", ".", "..") for p in parts):
        raise _refuse(field, "must be a relative name without '.', '..' or empty parts")
    if not all(_PART.match(p) for p in parts):
        raise _refuse(field, "each part of the name may hold letters, digits and '._+-' and must not start with '.'")
    return PurePosixPath(name)


def _check_file(path: Path, field: str, max_bytes: int) -> Path:
    try:
        info = os.stat(path)
    except OSError:
        raise _refuse(field, "the file cannot be read") from None
    if not stat.S_ISREG(info.st_mode):
        raise _refuse(field, "must name a regular file (not a folder, device or pipe)")
    if info.st_size > max_bytes:
        raise _refuse(field, f"the file has {info.st_size} bytes; the limit is {max_bytes} bytes")
    return path


def resolve_in_roots(name: str, field: str, roots: Sequence[Path], max_bytes: int) -> Path:
    """The real path of ``name`` in the first of ``roots`` that holds it, checked.

    Raises
    ------
    SceneError
        Naming ``field``: a bad name, no such file in the folders (also for a link that leads out
        of its folder), not a regular file, or larger than ``max_bytes``.
    """
    rel = check_relative_name(name, field)
    for root in roots:
        try:
            base = Path(root).resolve(strict=True)
            real = (base / rel).resolve(strict=True)
        except (OSError, RuntimeError):  # missing, or a symlink loop
            continue
        if not real.is_relative_to(base):
            continue  # a link out of the folder is as good as no file
        return _check_file(real, field, max_bytes)
    raise _refuse(field, f"no uploaded or input file named {name!r} (upload it with PUT /v1/files/{{name}})")


def resolve_local(name: str, field: str, base_dir: Path, max_bytes: int | None = None) -> Path:
    """``name`` against ``base_dir`` (the scene file's folder) unless absolute, checked.

    Raises :class:`SceneError` naming ``field`` if there is no such file, it is not a regular
    file, or it is larger than ``max_bytes`` (default :func:`max_input_bytes`).
    """
    if not name or "\x00" in name:
        raise _refuse(field, "must name a file")
    path = Path(name)
    if not path.is_absolute():
        path = Path(base_dir) / path
    if not path.exists():
        raise _refuse(field, f"no such file: {name!r} (a relative name is relative to the scene file's folder)")
    return _check_file(path, field, max_input_bytes() if max_bytes is None else max_bytes)
