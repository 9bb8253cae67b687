"""Schemathesis against a real API process: every check, a bounded number of examples, clean.

The process is ``api_test_server.py`` (uvicorn, the slow test executor), so runs that schemathesis
creates really execute. ``schemathesis.toml`` beside this file says why a schema-valid scene may
still be refused (cross-field rules); nothing else is relaxed. ``-w 1``: CPython 3.11's ``ast``
is not thread-safe for hypothesis' lambda descriptions (a SystemError in schemathesis itself).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from api_test_helpers import ApiProcess

HERE = Path(__file__).resolve().parent
ST = Path(sys.executable).with_name("st")


@pytest.mark.timeout(600)  # 34 s alone on the 2-core host, 70 s while other suites ran
def test_schemathesis_all_checks_clean(tmp_path: Path) -> None:
    if not ST.exists():
        pytest.fail(f"schemathesis is not installed in this environment ({ST}); pip install -r requirements-dev.txt")
    api = ApiProcess(tmp_path / "data", steps=3, delay_s=0.01).start()
    try:
        cmd = [str(ST), "--config-file", str(HERE / "schemathesis.toml"), "run", f"{api.url}/openapi.json",
               "--checks", "all", "--max-examples", "25", "--seed", "20", "--workers", "1",
               "--generation-database", "none", "--request-timeout", "10", "--no-color",
               "--suppress-health-check", "too_slow"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=500, cwd=tmp_path)
    finally:
        api.stop()
    log = api.log_path.read_text(errors="replace")
    assert "Traceback" not in log, f"the API logged an exception:\n{log[-4000:]}"
    assert done.returncode == 0, f"schemathesis found problems:\n{done.stdout[-8000:]}\n{done.stderr[-2000:]}"
    assert " passed" in done.stdout and "generated" in done.stdout
