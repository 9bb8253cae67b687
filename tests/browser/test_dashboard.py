"""The dashboard in a real browser: Debian's chromium driven by playwright-core (``dashboard.mjs``).

Needs ``/usr/bin/chromium`` (apt ``chromium``), ``node`` and ``npm ci`` in this folder. Without them
the test is skipped, unless the environment variable ``CI`` is set: then it fails.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "api"))

from api_test_helpers import ApiProcess  # noqa: E402

pytestmark = pytest.mark.browser

CHROMIUM = os.environ.get("FEMDEM_CHROMIUM", "/usr/bin/chromium")


def _missing() -> str | None:
    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} not found (apt-get install -y chromium)"
    if shutil.which("node") is None:
        return "node not found (apt-get install -y nodejs npm)"
    if not (HERE / "node_modules" / "playwright-core").is_dir():
        return f"playwright-core not installed (cd {HERE} && npm ci)"
    return None


@pytest.fixture
def browser_ready() -> None:
    why = _missing()
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"browser test cannot run in CI: {why}")
        pytest.skip(why)


def _not_blank(png: Path) -> dict:
    """Pixel statistics of a screenshot: its grey-level spread and share of non-white pixels."""
    from PIL import Image, ImageStat

    with Image.open(png) as img:
        grey = img.convert("L")
        stat = ImageStat.Stat(grey)
        hist = grey.histogram()
        non_white = 1.0 - sum(hist[250:]) / (grey.width * grey.height)
        return {"stddev": stat.stddev[0], "non_white": non_white, "size": grey.size}


@pytest.mark.timeout(180)
def test_dashboard_submit_watch_cancel(browser_ready, tmp_path: Path) -> None:
    server = ApiProcess(tmp_path / "data", steps=80, delay_s=0.15).start()
    shot = tmp_path / "dashboard.png"
    try:
        proc = subprocess.run(["node", str(HERE / "dashboard.mjs"), server.url, str(shot), CHROMIUM],
                              capture_output=True, text=True, timeout=150, cwd=HERE)
    finally:
        server.stop()
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no result from dashboard.mjs (exit {proc.returncode}): {proc.stderr[-3000:]}"
    seen = json.loads(lines[-1])
    assert seen["ok"], seen.get("error")
    assert seen["url"].endswith("/ui")
    assert "elastic-plate-neo-hookean" in seen["examples"]
    assert any("macro.material.nu" in e for e in seen["invalidErrors"]), seen["invalidErrors"]
    counts = seen["pointCounts"]
    assert counts[-1] > counts[0] and counts == sorted(counts), counts  # the curve grows
    assert seen["rowStateBeforeCancel"] in ("running", "queued")
    assert seen["finalState"] == "cancelled"
    assert seen["pointsAfterCancel"][1] == seen["pointsAfterCancel"][0]
    assert seen["workers"] == "2" and seen["jobsRate"] != "–"
    # The refused scene's 422 is logged by the browser as a failed resource load; nothing else may be.
    assert [e for e in seen["consoleErrors"] if "status of 422" not in e] == []
    pixels = _not_blank(shot)
    assert pixels["size"] == (1400, 900)
    assert pixels["stddev"] > 20 and pixels["non_white"] > 0.05, pixels
    keep = os.environ.get("FEMDEM_SCREENSHOT_OUT")
    if keep:
        shutil.copy(shot, keep)
