"""Where the browser tests find Debian's chromium and how they start it (see ``conftest.py``)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ARGS", "CHROMIUM", "missing"]

CHROMIUM = os.environ.get("FEMDEM_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def missing() -> str | None:
    """Why the browser tests cannot run here, or None when they can."""
    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} not found (apt-get install -y chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright not installed (pip install -r requirements-dev.txt)"
    return None
