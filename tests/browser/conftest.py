"""The browser tests' shared set-up: Debian's chromium, driven by Python playwright.

Playwright's wheel (PyPI) carries its own driver; the browser is Debian's ``/usr/bin/chromium``
(apt ``chromium``, or ``FEMDEM_CHROMIUM``), passed as ``executable_path``, so nothing is downloaded
and no npm registry is needed. Without chromium or playwright a browser test is skipped, unless the
environment variable ``CI`` is set: then it fails.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "api"))
sys.path.insert(0, str(HERE))

from browser_helpers import missing  # noqa: E402


@pytest.fixture
def browser_ready() -> None:
    why = missing()
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"browser test cannot run in CI: {why}")
        pytest.skip(why)
