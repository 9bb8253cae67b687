"""The dashboard in a real browser: Debian's chromium driven by Python playwright.

Set-up (chromium, playwright, skip or fail in CI) in ``conftest.py``.

Steps, as a user would: open ``/`` (redirected to ``/ui``), submit an invalid scene and see the
failing field named, submit an example scene, watch the stress-strain curve grow, take a
screenshot, cancel the run and wait for ``cancelled``; the curve stops growing once the stream has
said so.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest
from api_test_helpers import ApiProcess
from browser_helpers import ARGS, CHROMIUM

pytestmark = pytest.mark.browser

EXAMPLE = "elastic-plate-neo-hookean"


def _not_blank(png: Path) -> dict:
    """Pixel statistics of a screenshot: its grey-level spread and share of non-white pixels."""
    from PIL import Image, ImageStat

    with Image.open(png) as img:
        grey = img.convert("L")
        stat = ImageStat.Stat(grey)
        hist = grey.histogram()
        non_white = 1.0 - sum(hist[250:]) / (grey.width * grey.height)
        return {"stddev": stat.stddev[0], "non_white": non_white, "size": grey.size}


def _points(page) -> int:
    return int(page.get_attribute("#plot", "data-points") or 0)


def _drive(url: str, shot: Path) -> dict:
    """Walk the dashboard as a user does; return what was seen."""
    from playwright.sync_api import sync_playwright

    seen: dict = {"console_errors": []}
    profile = tempfile.mkdtemp(prefix="femdem-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, args=ARGS, headless=True,
                viewport={"width": 1400, "height": 900})
            try:
                page = context.pages[0] if context.pages else context.new_page()
                page.on("console", lambda m: m.type == "error" and seen["console_errors"].append(m.text))
                page.on("pageerror", lambda e: seen["console_errors"].append(str(e)))

                page.goto(f"{url}/", wait_until="domcontentloaded")
                seen["url"] = page.url
                page.wait_for_selector(f'#scene-example option[value="{EXAMPLE}"]', state="attached",
                                       timeout=10_000)
                seen["examples"] = page.eval_on_selector_all(
                    "#scene-example option", "os => os.map(o => o.value).filter(Boolean)")

                # An invalid scene is refused and the failing field is named on the page.
                page.select_option("#scene-example", EXAMPLE)
                toml = page.input_value("#scene-text")
                page.fill("#scene-text", re.sub(r"nu = 0\.3", "nu = 0.7", toml, count=1))
                page.click("#submit")
                page.wait_for_selector("#submit-errors li", timeout=10_000)
                seen["invalid_errors"] = page.eval_on_selector_all(
                    "#submit-errors li", "lis => lis.map(li => li.textContent)")

                # A valid scene is accepted and appears in the table.
                page.select_option("#scene-example", "")
                page.select_option("#scene-example", EXAMPLE)
                page.click("#submit")
                page.wait_for_function(
                    "() => /accepted/.test(document.querySelector('#submit-status').textContent)",
                    timeout=10_000)
                seen["status"] = page.text_content("#submit-status")
                run_id = re.search(r"Run (\w+)", seen["status"]).group(1)
                row = f'#runs tbody tr[data-run-id="{run_id}"]'
                page.wait_for_selector(row, timeout=10_000)

                # The curve grows while steps converge: sampled on the page's own clock.
                counts = []
                for _ in range(8):
                    counts.append(_points(page))
                    page.wait_for_timeout(400)
                seen["point_counts"] = counts
                page.wait_for_function("() => Number(document.querySelector('#plot').dataset.points) >= 5",
                                       timeout=20_000)
                seen["row_state_before_cancel"] = page.get_attribute(row, "data-state")
                page.wait_for_function(
                    "() => document.querySelector('#stat-jobs-rate').textContent !== '–'", timeout=10_000)
                seen["workers"] = page.text_content("#stat-workers")
                seen["jobs_rate"] = page.text_content("#stat-jobs-rate")
                page.wait_for_timeout(300)
                page.screenshot(path=str(shot), full_page=False)

                # Cancel: the state becomes 'cancelled' and the curve stops growing.
                page.click(f"{row} button.cancel")
                page.wait_for_selector(f'{row}[data-state="cancelled"]', timeout=15_000)
                seen["final_state"] = page.get_attribute(row, "data-state")
                # Steps converged before the cancellation still arrive; once the stream has said
                # 'cancelled' none do.
                page.wait_for_selector('#plot[data-stream-state="cancelled"]', state="attached",
                                       timeout=15_000)
                at_cancel = _points(page)
                page.wait_for_timeout(1200)
                seen["points_after_cancel"] = [at_cancel, _points(page)]
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return seen


@pytest.mark.timeout(180)
def test_dashboard_submit_watch_cancel(browser_ready, tmp_path: Path) -> None:
    server = ApiProcess(tmp_path / "data", steps=80, delay_s=0.15).start()
    shot = tmp_path / "dashboard.png"
    try:
        seen = _drive(server.url, shot)
    finally:
        server.stop()
    assert seen["url"].endswith("/ui")
    assert EXAMPLE in seen["examples"]
    assert any("macro.material.nu" in e for e in seen["invalid_errors"]), seen["invalid_errors"]
    counts = seen["point_counts"]
    assert counts[-1] > counts[0] and counts == sorted(counts), counts  # the curve grows
    assert seen["row_state_before_cancel"] in ("running", "queued")
    assert seen["final_state"] == "cancelled"
    assert seen["points_after_cancel"][1] == seen["points_after_cancel"][0]
    assert seen["workers"] == "2" and seen["jobs_rate"] != "–"
    # The refused scene's 422 is logged by the browser as a failed resource load; nothing else may be.
    assert [e for e in seen["console_errors"] if "status of 422" not in e] == []
    pixels = _not_blank(shot)
    assert pixels["size"] == (1400, 900)
    assert pixels["stddev"] > 20 and pixels["non_white"] > 0.05, pixels
    keep = os.environ.get("FEMDEM_SCREENSHOT_OUT")
    if keep:
        shutil.copy(shot, keep)
