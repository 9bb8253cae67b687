"""Fixtures of the service tests: the embedded reference run of the reduced demo scene."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run_helpers import small_scene  # noqa: E402


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    """Results folder of the embedded run (``workers=0``, RVE jobs in this process) of the reduced
    demo scene: what every distributed run must reproduce bitwise."""
    from femdem_macro.runner import execute

    out = tmp_path_factory.mktemp("ref") / "run"
    summary = execute(small_scene(), out, workers=0)
    assert summary["completed"] and summary["steps"] == 2
    return out
