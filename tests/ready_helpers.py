"""Helpers shared by the tests that start a server process (API, ``femdem serve``).

The folder ``tests/`` is on ``sys.path`` while pytest runs (its ``conftest.py`` has no package), so
any test module or helper can ``from ready_helpers import wait_ready``.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["wait_ready"]


def wait_ready(url: str, proc: subprocess.Popen, *, timeout_s: float, what: str, log_path: Path | None = None,
               on_timeout: Callable[[], None] | None = None, every_s: float = 0.1) -> None:
    """Poll ``url + "/readyz"`` until it answers 200.

    Raises ``RuntimeError`` (with the last 3000 characters of ``log_path``, if given) when ``proc``
    exits first or when ``timeout_s`` [s] pass; ``on_timeout`` (e.g. stopping the process) runs
    before the timeout error is raised.
    """
    import httpx

    def tail() -> str:
        if log_path is None:
            return ""
        try:
            return Path(log_path).read_text(errors="replace")[-3000:]
        except OSError:
            return ""

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{what} exited with {proc.returncode}: {tail()}")
        try:
            if httpx.get(url + "/readyz", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(every_s)
    if on_timeout is not None:
        on_timeout()
    raise RuntimeError(f"{what} not ready within {timeout_s} s: {tail()}")
