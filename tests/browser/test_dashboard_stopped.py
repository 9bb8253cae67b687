"""The dashboard shows a run that stopped early as 'stopped', with its reason in the run's row
(visible text, not only a tooltip): a real API process with the real executor runs the elastic
plate compressed by 150 % of its height, which the driver stops (issue 20, item 3)."""

from __future__ import annotations

import json
import shutil
import tempfile
import urllib.request
from pathlib import Path

import pytest

from api_test_helpers import PLATE, ApiProcess
from browser_helpers import ARGS, CHROMIUM

pytestmark = pytest.mark.browser


def _stopping_plate() -> bytes:
    text = PLATE.read_text()
    for old, new in (("nx = 4", "nx = 2"), ("ny = 8", "ny = 2"), ("uy = -0.02", "uy = -0.15"),
                     ("[solver.macro]", "[solver.macro]\nmin_increment = 0.01")):
        assert old in text, old
        text = text.replace(old, new)
    return text.encode()


@pytest.mark.timeout(240)
def test_a_stopped_run_shows_its_reason_in_its_row(browser_ready, tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    server = ApiProcess(tmp_path / "data", real_executor=True).start()
    profile = tempfile.mkdtemp(prefix="femdem-chromium-")
    try:
        req = urllib.request.Request(f"{server.url}/v1/runs", data=_stopping_plate(), method="POST",
                                     headers={"Content-Type": "application/toml"})
        run_id = json.loads(urllib.request.urlopen(req, timeout=30).read())["id"]
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS,
                                                            headless=True, viewport={"width": 1400, "height": 900})
            try:
                page = context.pages[0] if context.pages else context.new_page()
                page.goto(f"{server.url}/", wait_until="domcontentloaded")
                row = f'#runs tbody tr[data-run-id="{run_id}"]'
                page.wait_for_selector(f'{row}[data-state="stopped"]', timeout=180_000)
                state_text = page.text_content(f"{row} .state")
                reason = page.locator(f"{row} .run-reason")
                assert reason.is_visible()
                reason_text = reason.text_content()
                box = reason.bounding_box()
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
        server.stop()
    assert state_text == "stopped"
    assert reason_text.startswith("step below dt_min=0.01 at t="), reason_text
    assert "degenerate element" in reason_text or "inverted element" in reason_text
    assert box is not None and box["width"] > 50 and box["height"] > 5
