"""Checks of ``femdem run``'s options, made before anything is written (exit 2 naming the option).

:func:`require_options` and :func:`load_scene_or_exit` turn a failed check or an invalid scene
into that exit; every package's ``femdem`` sub-commands (entry-point group ``femdem.commands``)
use them, so that they all refuse bad input alike.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlsplit

import typer
from rich.console import Console

from .scene import Scene, SceneError, load_scene

__all__ = [
    "OptionError",
    "MAX_WORKERS",
    "check_workers",
    "check_store_url",
    "check_broker_url",
    "check_out_dir",
    "check_out_empty",
    "require_options",
    "load_scene_or_exit",
]

_err = Console(stderr=True)

MAX_WORKERS = 1024
"""Most local worker processes ``--workers`` may ask for."""

_BROKER = re.compile(r"^(tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\*|[0-9]{1,5})|ipc://\S+|inproc://\S+)$")


class OptionError(ValueError):
    """A command-line option that cannot be used: ``option`` names it (``--workers``)."""

    def __init__(self, option: str, message: str):
        self.option = option
        self.message = message
        super().__init__(f"{option}: {message}")


def check_workers(workers: int) -> None:
    """-1 (one per core), 0 (in this process) or 1 to :data:`MAX_WORKERS` processes."""
    if workers < -1 or workers > MAX_WORKERS:
        raise OptionError(
            "--workers", f"must be -1 (one per core), 0 (in this process) or 1 to {MAX_WORKERS}, got {workers}"
        )


def check_store_url(url: str) -> None:
    """'' (the run folder's store), ``local:PATH`` / ``file:PATH`` or ``redis://HOST:PORT/DB`` (``rediss://``,
    ``unix://``); the URL is parsed, not connected to."""
    if url == "":
        return
    if url.startswith(("local:", "file:")):
        path = url.split(":", 1)[1].removeprefix("//")
        if not path:
            raise OptionError("--store", f"{url!r} names no folder (use local:/path/to/dir)")
        if Path(path).exists() and not Path(path).is_dir():
            raise OptionError("--store", f"{path!r} exists and is not a folder")
        return
    if url.startswith(("redis://", "rediss://", "unix://")):
        try:
            parts = urlsplit(url)
            parts.port  # noqa: B018 - raises ValueError for a port out of range or not a number
        except ValueError as exc:
            raise OptionError("--store", f"not a valid Redis URL: {exc}") from None
        if url.startswith("redis") and not parts.hostname:
            raise OptionError("--store", f"{url!r} names no host (redis://HOST:PORT/DB)")
        return
    raise OptionError("--store", f"unknown scheme in {url!r}: use local:/path or redis://HOST:PORT/DB")


def check_broker_url(url: str) -> None:
    """'' (a free loopback port), ``tcp://HOST:PORT`` (``*`` for any port), ``ipc://PATH`` or ``inproc://NAME``."""
    if url == "":
        return
    match = _BROKER.match(url)
    if not match or (match.group(3) not in (None, "*") and not 0 < int(match.group(3)) < 65536):
        raise OptionError("--broker", f"not a ZeroMQ endpoint: {url!r} (use tcp://HOST:PORT, ipc://PATH)")


def check_out_dir(out_dir: Path | None) -> None:
    """``--out`` must be a folder that exists or can be created (not a file, not under a file)."""
    if out_dir is None:
        return
    path = Path(out_dir)
    if path.exists():
        if not path.is_dir():
            raise OptionError("--out", f"{str(path)!r} exists and is not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OptionError("--out", f"{str(path)!r} is not writable")
        return
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise OptionError("--out", f"{str(parent)!r} is not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OptionError("--out", f"cannot create a folder in {str(parent)!r} (not writable)")
            return


def check_out_empty(out_dir: Path | None, force: bool, *, resume_hint: str = "") -> None:
    """``--out`` must not hold anything yet unless ``force`` (a run writes its files there and would
    mix them with, or replace, what is there). ``resume_hint``: the command that continues the run
    the folder may hold, named in the error."""
    if out_dir is None or force:
        return
    path = Path(out_dir)
    try:
        entries = sorted(p.name for p in path.iterdir()) if path.is_dir() else []
    except OSError as exc:
        raise OptionError("--out", f"cannot list {str(path)!r}: {exc.strerror}") from None
    if entries:
        shown = ", ".join(entries[:4]) + (", ..." if len(entries) > 4 else "")
        hint = f"{resume_hint} continues an interrupted run there; " if resume_hint else ""
        raise OptionError("--out", f"{str(path)!r} is not empty ({shown}): {hint}--force replaces its run files")


def require_options(*checks: Callable[[], None]) -> None:
    """Run option checks (``lambda: check_workers(w)``, ...); exit 2 naming the first bad option."""
    for check in checks:
        try:
            check()
        except OptionError as exc:
            _err.print(f"[red]error:[/] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None


def load_scene_or_exit(scene: Path) -> Scene:
    """The scene in file ``scene``; exit 2 naming each invalid field if it is not valid."""
    try:
        return load_scene(scene)
    except SceneError as exc:
        for e in exc.errors:
            _err.print(f"[red]invalid scene[/] {exc.source}: {e}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
