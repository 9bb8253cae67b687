"""A run's output files over HTTP: which files a client may list and download, their media types,
the zip of them, and the URLs of the paths an executor's summary names.

What a client sees of ``runs/<id>/`` is every regular file under it except

* ``store/``: the snapshot store of ``femdem run``'s default ``local:OUT/store`` (its objects are
  content-addressed bytes meaningful only to the RVE engine; read committed RVEs with
  :func:`femdem_macro.run_results.open_run` instead),
* hidden files and folders (``.name``: the temporaries of atomic writes), and
* symbolic links (a link could name a file outside the run's folder).

A requested path is relative, ``/``-separated, without ``.``, ``..``, empty or hidden parts;
anything else is refused (:class:`BadRunPath`, :data:`PATH_PATTERN`) before the file system is
looked at; a path under ``store/``, to a link or to no regular file is :class:`NoRunFile`.
"""

from __future__ import annotations

import os
import stat
import zipfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import Any

__all__ = [
    "HIDDEN_DIRS",
    "PATH_PATTERN",
    "PATH_RULE",
    "MEDIA_TYPES",
    "BadRunPath",
    "NoRunFile",
    "media_type",
    "is_inline",
    "check_run_path",
    "resolve_run_file",
    "list_run_files",
    "zip_run_files",
    "summary_with_urls",
]

HIDDEN_DIRS = frozenset({"store"})
"""Top-level folders of a run that are not served (the snapshot store's internals)."""

MEDIA_TYPES = {
    ".json": "application/json",
    ".png": "image/png",
    ".pdf": "application/pdf",
    ".svg": "image/svg+xml",
    ".csv": "text/csv; charset=utf-8",
    ".txt": "text/plain; charset=utf-8",
    ".log": "text/plain; charset=utf-8",
    ".toml": "application/toml",
    # ParaView's XML formats (VTU, PVD, VTP: base64-encoded binary inline, well-formed XML); no IANA
    # type exists for them, and ParaView goes by the file name, so they are sent as XML attachments
    ".vtu": "application/xml",
    ".pvd": "application/xml",
    ".vtp": "application/xml",
    ".msh": "application/octet-stream",
    ".npz": "application/octet-stream",
}
"""Media type by file suffix; anything else is ``application/octet-stream``."""

_PART = r"[^/.\\\x00][^/\\\x00]{0,254}"
PATH_PATTERN = rf"^{_PART}(/{_PART})*$"
"""What a requested path must look like (the OpenAPI document says it): relative, ``/``-separated
parts of 1 to 255 characters, none starting with ``.``, no backslash or NUL."""
PATH_RULE = (
    "a path in the run's folder: relative, '/'-separated parts of 1 to 255 characters, none starting with '.' "
    "(no '.', '..' or hidden files), no backslash"
)
"""The rule of :data:`PATH_PATTERN` in words (the message of a 422)."""

_INLINE = ("image/", "application/pdf", "application/json", "text/")
_STORED = frozenset({".png", ".pdf", ".npz", ".zip"})  # already compressed: stored in the zip as they are


class BadRunPath(ValueError):
    """A requested path that can never name a run's file (absolute, ``..``, hidden part, ...)."""


class NoRunFile(LookupError):
    """No file that a client may download has this path in the run's folder."""


def media_type(path: str | Path) -> str:
    """The ``Content-Type`` of a run's file, from its suffix (:data:`MEDIA_TYPES`)."""
    return MEDIA_TYPES.get(Path(path).suffix.lower(), "application/octet-stream")


def is_inline(content_type: str) -> bool:
    """Whether a browser may show the file (``Content-Disposition: inline``) rather than save it."""
    return content_type.startswith(_INLINE) and not content_type.startswith("application/xml")


def check_run_path(path: str) -> PurePosixPath:
    """The relative path ``path`` names, or :class:`BadRunPath` saying why it cannot name a run's file."""
    if not path:
        raise BadRunPath("is empty")
    if "\x00" in path or "\\" in path:
        raise BadRunPath("must not contain NUL or backslash characters")
    if path.startswith("/"):
        raise BadRunPath("must be relative to the run's folder, not absolute")
    parts = path.split("/")
    if any(p in ("", ".", "..") for p in parts):
        raise BadRunPath("must not contain '.', '..' or empty parts")
    if any(p.startswith(".") for p in parts):
        raise BadRunPath("must not name hidden files or folders")
    return PurePosixPath(path)


def resolve_run_file(run_dir: Path, path: str) -> Path:
    """The regular file ``run_dir / path`` that a client may download.

    Raises
    ------
    BadRunPath
        The path cannot name a run's file (:func:`check_run_path`).
    NoRunFile
        No such regular file, or a symbolic link on the way to it.
    """
    rel = check_run_path(path)
    if rel.parts[0] in HIDDEN_DIRS:  # not listed: the same answer as for a file that does not exist
        raise NoRunFile(path)
    root = Path(run_dir)
    current = root
    for part in rel.parts:  # no component may be a link (not even one that stays inside)
        current = current / part
        try:
            st = os.lstat(current)
        except OSError:  # missing, a file on the way, too long a path, unreadable folder, ...
            raise NoRunFile(path) from None
        if stat.S_ISLNK(st.st_mode):
            raise NoRunFile(path)
    if not stat.S_ISREG(st.st_mode):
        raise NoRunFile(path)
    return current


def _walk(root: Path) -> Iterator[tuple[str, os.stat_result]]:
    """``(relative posix path, lstat)`` of the servable regular files under ``root``, sorted."""
    if not root.is_dir():
        return
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        here = Path(dirpath)
        top = here == root
        dirnames[:] = sorted(
            d
            for d in dirnames
            if not d.startswith(".") and not (top and d in HIDDEN_DIRS) and not (here / d).is_symlink()
        )
        for name in sorted(filenames):
            if name.startswith("."):
                continue
            try:
                st = os.lstat(here / name)
            except FileNotFoundError:  # replaced or removed while we walk
                continue
            if stat.S_ISREG(st.st_mode):
                yield (here / name).relative_to(root).as_posix(), st


def list_run_files(run_dir: Path) -> list[dict[str, Any]]:
    """The files of a run a client may download: ``[{"path", "size", "content_type"}]``, by path."""
    return [{"path": p, "size": st.st_size, "content_type": media_type(p)} for p, st in _walk(Path(run_dir))]


class _Sink:
    """A write-only, unseekable file for :class:`zipfile.ZipFile`: collects what it is given."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.written = 0

    def write(self, data: bytes) -> int:
        self.chunks.append(bytes(data))
        self.written += len(data)
        return len(data)

    def tell(self) -> int:
        return self.written

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    def take(self) -> bytes:
        out = b"".join(self.chunks)
        self.chunks.clear()
        return out


def zip_run_files(run_dir: Path, prefix: str, chunk_bytes: int = 1 << 20) -> Iterator[bytes]:
    """The servable files of ``run_dir`` as a zip archive, produced piece by piece.

    Entries are named ``prefix/<path>``; JSON, XML and other text is deflated, PNG, PDF and NPZ
    (compressed already) are stored. A file removed while the archive is made is left out; one
    replaced (``progress.json`` of a running run) is taken as it was when opened.
    """
    sink = _Sink()
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for rel, _st in _walk(Path(run_dir)):
            try:
                src = open(Path(run_dir) / rel, "rb")
            except FileNotFoundError:
                continue
            with src:
                method = zipfile.ZIP_STORED if Path(rel).suffix.lower() in _STORED else zipfile.ZIP_DEFLATED
                info = zipfile.ZipInfo.from_file(Path(run_dir) / rel, f"{prefix}/{rel}")
                info.compress_type = method
                with zf.open(info, "w") as dst:
                    while block := src.read(chunk_bytes):
                        dst.write(block)
                        if sink.chunks:
                            yield sink.take()
            if sink.chunks:
                yield sink.take()
    yield sink.take()  # the central directory


def summary_with_urls(summary: dict[str, Any] | None, run_dir: Path, files_url: str) -> dict[str, Any] | None:
    """The summary with ``paraview_urls`` and ``figures_urls`` beside its ``paraview`` and ``figures``.

    Each server path under ``run_dir`` becomes ``files_url + "/" + <its path in the folder>``
    (``/v1/runs/<id>/files/paraview/macro.pvd``); a path outside the folder gets ``None``.
    """
    if not summary:
        return summary
    out = dict(summary)
    roots = [Path(run_dir), Path(run_dir).resolve()]
    for key in ("paraview", "figures"):
        paths = summary.get(key)
        if not isinstance(paths, list):
            continue
        urls: list[str | None] = []
        for p in paths:
            url = None
            for root in roots:
                try:
                    url = f"{files_url}/{Path(str(p)).relative_to(root).as_posix()}"
                    break
                except ValueError:
                    continue
            urls.append(url)
        out[f"{key}_urls"] = urls
    return out
