"""The upload area (``PUT /v1/files/{name}``) and the inputs a run takes from it.

Uploaded files live flat in ``DATA/files``. When a run is submitted, every file its scene names is
looked up there (then in the operator's ``input_dir``) with
:func:`femdem_protocol.input_files.resolve_in_roots` and copied into the run's own folder
(``runs/<id>/inputs``), so replacing or deleting an upload later changes no queued run, and a
resumed run reads what its first attempt read.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import uuid
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field

from femdem_protocol.input_files import file_fields, resolve_in_roots, with_files
from femdem_protocol.scene import FieldError, SceneError

__all__ = [
    "FilePublic",
    "FilesPublic",
    "UploadArea",
    "FileTooLarge",
    "UploadAreaFull",
    "NoSuchFile",
    "NAME_PATTERN",
    "resolve_scene_files",
    "check_scene_files",
    "copy_run_inputs",
    "scene_with_run_inputs",
]

NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9._+-]{0,127}$"
_NAME = re.compile(NAME_PATTERN)


class FilePublic(BaseModel):
    """One uploaded file."""

    name: str
    size: int = Field(description="Bytes.")
    sha256: str


class FilesPublic(BaseModel):
    """The upload area's files, by name."""

    data: list[FilePublic]
    count: int
    total_bytes: int


class FileTooLarge(ValueError):
    """An upload over the per-file limit (413)."""


class UploadAreaFull(RuntimeError):
    """An upload that would take the area over its total limit (507)."""


class NoSuchFile(KeyError):
    """No uploaded file has this name (404)."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


class UploadArea:
    """Files in one flat folder with a per-file and a total size limit.

    Parameters
    ----------
    folder : the upload folder (created)
    max_file_bytes : largest file, bytes
    max_total_bytes : largest sum of all files, bytes
    """

    def __init__(self, folder: Path, max_file_bytes: int, max_total_bytes: int):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.max_file_bytes = max_file_bytes
        self.max_total_bytes = max_total_bytes

    def _path(self, name: str) -> Path:
        if not _NAME.match(name):
            raise NoSuchFile(name)
        return self.folder / name

    def _public(self, path: Path) -> FilePublic:
        return FilePublic(name=path.name, size=path.stat().st_size, sha256=_sha256(path))

    def _files(self) -> list[Path]:
        return sorted(p for p in self.folder.iterdir() if _NAME.match(p.name) and p.is_file())

    def total_bytes(self, *, excluding: str | None = None) -> int:
        """Sum of the files' sizes, bytes."""
        return sum(p.stat().st_size for p in self._files() if p.name != excluding)

    def list(self) -> FilesPublic:
        """Every file with its size and digest."""
        files = [self._public(p) for p in self._files()]
        return FilesPublic(data=files, count=len(files), total_bytes=sum(f.size for f in files))

    def get(self, name: str) -> FilePublic:
        """One file's size and digest; :class:`NoSuchFile` if absent."""
        path = self._path(name)
        if not path.is_file():
            raise NoSuchFile(name)
        return self._public(path)

    def delete(self, name: str) -> None:
        """Remove a file; :class:`NoSuchFile` if absent (runs keep their own copies)."""
        path = self._path(name)
        try:
            path.unlink()
        except FileNotFoundError:
            raise NoSuchFile(name) from None

    async def put(self, name: str, chunks: AsyncIterator[bytes]) -> tuple[FilePublic, bool]:
        """Write ``name`` from ``chunks`` atomically (a new file or a replacement); returns (file, created).

        Raises :class:`FileTooLarge` past ``max_file_bytes`` and :class:`UploadAreaFull` if the
        area would exceed ``max_total_bytes``; nothing is left behind then.
        """
        if not _NAME.match(name):
            raise SceneError([FieldError("path.name", f"must match {NAME_PATTERN}")])
        target = self.folder / name
        room = self.max_total_bytes - self.total_bytes(excluding=name)
        tmp = self.folder / f".upload-{uuid.uuid4().hex}"
        size = 0
        try:
            with open(tmp, "wb") as fh:
                async for chunk in chunks:
                    size += len(chunk)
                    if size > self.max_file_bytes:
                        raise FileTooLarge(f"the file is larger than {self.max_file_bytes} bytes")
                    if size > room:
                        raise UploadAreaFull(f"the upload area holds at most {self.max_total_bytes} bytes")
                    fh.write(chunk)
                fh.flush()
                os.fsync(fh.fileno())
            if size == 0:
                raise SceneError([FieldError("body", "the file is empty")])
            created = not target.exists()
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
        return self._public(target), created


def resolve_scene_files(scene: dict[str, Any], roots: list[Path], max_bytes: int) -> dict[str, tuple[str, Path]]:
    """``{field: (name, real path)}`` of every file the submitted scene names; SceneError naming the field."""
    errors: list[FieldError] = []
    found: dict[str, tuple[str, Path]] = {}
    for field, name in file_fields(scene).items():
        try:
            found[field] = (name, resolve_in_roots(name, field, roots, max_bytes))
        except SceneError as exc:
            errors += exc.errors
    if errors:
        raise SceneError(errors, "request body")
    return found


def check_scene_files(scene: dict[str, Any], files: dict[str, tuple[str, Path]], limits: Any = None) -> None:
    """Read the resolved files as the run will (:func:`femdem_macro.preflight.preflight`): a packing
    that is not one, a mesh meshio cannot read or one without the faces the scene's conditions name
    is refused now (SceneError naming the field), not when the run starts. Messages give the names
    the scene used, never the server's paths."""
    if not files:
        return
    from femdem_protocol.scene import parse_scene

    from ..preflight import preflight

    local = with_files(scene, {field: str(path) for field, (_, path) in files.items()})
    problems = preflight(parse_scene(local, source="request body", limits=limits), Path("/"))
    if problems:

        def clean(message: str) -> str:
            for name, path in files.values():
                message = message.replace(str(path), name).replace(str(path.parent), "")
            return message

        raise SceneError([FieldError(e.path, clean(e.message)) for e in problems], "request body")


def copy_run_inputs(files: dict[str, tuple[str, Path]], inputs_dir: Path) -> None:
    """Copy the resolved files into the run's ``inputs`` folder under the names the scene gives."""
    for name, path in files.values():
        target = inputs_dir / name
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.tmp")
        shutil.copyfile(path, tmp)
        os.replace(tmp, target)


def scene_with_run_inputs(scene: dict[str, Any], inputs_dir: Path, max_bytes: int) -> dict[str, Any]:
    """The stored scene with its file names replaced by the run's own copies (absolute paths).

    A name the run's folder does not hold is refused naming the field, as at submission.
    """
    fields = file_fields(scene)
    if not fields:
        return scene
    resolved = resolve_scene_files(scene, [inputs_dir], max_bytes)
    return with_files(scene, {field: str(path) for field, (_, path) in resolved.items()})
