"""What every run records: its inputs, seed and software versions, written atomically.

A results folder holds ``manifest.json`` (the resolved scene, its hash, the scene file's text,
seeds, versions, command line, start and end time, status) next to the run's results. Files are
written to a temporary name and renamed, so a crash never leaves a half-written file.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from femdem_protocol.plain import json_default

__all__ = ["software_versions", "new_run_dir", "write_json_atomic", "write_bytes_atomic", "RunRecord"]

_PACKAGES = ("femdem-protocol", "femdem-rve", "femdem-macro", "numpy", "numba", "llvmlite", "scipy", "pydantic",
             "pyzmq", "msgpack", "redis", "meshio", "fastapi")


def _git_commit(where: Path) -> str | None:
    try:
        r = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if r.returncode != 0:
        return None
    dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, timeout=5).stdout.strip()
    return r.stdout.strip() + ("-dirty" if dirty else "")


def software_versions() -> dict[str, Any]:
    """Versions of Python, the platform, femdem's packages and its numerical dependencies."""
    pkgs: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            pkgs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pkgs[name] = None
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "packages": pkgs,
        "git_commit": _git_commit(Path(__file__).resolve().parent),
    }


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def new_run_dir(name: str, base: Path = Path("out")) -> Path:
    """A new, not yet existing folder ``base/<name>-<UTC time>[-k]`` (created)."""
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
    base.mkdir(parents=True, exist_ok=True)
    for k in range(1000):
        path = base / (f"{name}-{stamp}" + (f"-{k}" if k else ""))
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise RuntimeError(f"cannot create a new run folder under {base}")


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` via a temporary file and an atomic rename
    (:func:`write_bytes_atomic`; encoded first, so a value JSON cannot hold writes nothing)."""
    write_bytes_atomic(path, json.dumps(obj, indent=1, default=json_default, allow_nan=False).encode("utf-8"))


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file (fsync-ed) and an atomic rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class RunRecord:
    """The manifest of one run: created at start (status 'running'), completed at the end."""

    def __init__(self, out_dir: Path, scene_dict: dict[str, Any], scene_hash: str, scene_text: str | None = None,
                 extra: dict[str, Any] | None = None):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / "manifest.json"
        self.data: dict[str, Any] = {
            "format": "femdem-run/1",
            "status": "running",
            "started": _now(),
            "finished": None,
            "argv": sys.argv,
            "scene": scene_dict,
            "scene_hash": scene_hash,
            "scene_text": scene_text,
            "seed": scene_dict.get("material", {}).get("seed"),
            "versions": software_versions(),
            **(extra or {}),
        }
        write_json_atomic(self.path, self.data)

    def update(self, **fields: Any) -> None:
        """Add or replace fields and rewrite the manifest."""
        self.data.update(fields)
        write_json_atomic(self.path, self.data)

    def finish(self, status: str, **fields: Any) -> None:
        """Mark the run finished with ``status`` ('completed', 'failed', 'cancelled')."""
        self.update(status=status, finished=_now(), **fields)
