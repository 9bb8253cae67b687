// Drive Debian's chromium through the femdem dashboard and print what was seen as one JSON line.
// Usage: node dashboard.mjs <server url> <screenshot.png> [chromium path]
// Steps: open /ui, refuse an invalid scene (field named), submit an example scene, watch the
// stress–strain curve grow, take a screenshot, cancel the run and wait for 'cancelled'.
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, screenshot, executablePath = "/usr/bin/chromium"] = process.argv.slice(2);
if (!url || !screenshot) {
  console.error("usage: node dashboard.mjs <server url> <screenshot.png> [chromium path]");
  process.exit(2);
}

const ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync"];
const EXAMPLE = "elastic-plate-neo-hookean";
const sleep = ms => new Promise(r => setTimeout(r, ms));

const profile = mkdtempSync(join(tmpdir(), "femdem-chromium-"));
const result = { ok: false, consoleErrors: [] };
let context;
try {
  context = await chromium.launchPersistentContext(profile, {
    executablePath, args: ARGS, headless: true, viewport: { width: 1400, height: 900 },
  });
  const page = context.pages()[0] ?? await context.newPage();
  page.on("console", m => { if (m.type() === "error") result.consoleErrors.push(m.text()); });
  page.on("pageerror", e => result.consoleErrors.push(String(e)));

  await page.goto(`${url}/`, { waitUntil: "domcontentloaded" });
  result.url = page.url();
  await page.waitForSelector(`#scene-example option[value="${EXAMPLE}"]`, { state: "attached", timeout: 10000 });
  result.examples = await page.$$eval("#scene-example option", os => os.map(o => o.value).filter(Boolean));

  // An invalid scene is refused and the failing field is named on the page.
  await page.selectOption("#scene-example", EXAMPLE);
  const toml = await page.inputValue("#scene-text");
  await page.fill("#scene-text", toml.replace(/nu = 0\.3/, "nu = 0.7"));
  await page.click("#submit");
  await page.waitForSelector("#submit-errors li", { timeout: 10000 });
  result.invalidErrors = await page.$$eval("#submit-errors li", lis => lis.map(li => li.textContent));

  // A valid scene is accepted and appears in the table.
  await page.selectOption("#scene-example", "");
  await page.selectOption("#scene-example", EXAMPLE);
  await page.click("#submit");
  await page.waitForFunction(() => /accepted/.test(document.querySelector("#submit-status").textContent), null,
    { timeout: 10000 });
  result.status = await page.textContent("#submit-status");
  const runId = result.status.match(/Run (\w+)/)[1];
  result.runId = runId;
  const row = `#runs tbody tr[data-run-id="${runId}"]`;
  await page.waitForSelector(row, { timeout: 10000 });

  // The curve grows while steps converge.
  const counts = [];
  for (let i = 0; i < 8; i++) {
    counts.push(Number(await page.getAttribute("#plot", "data-points")));
    await sleep(400);
  }
  result.pointCounts = counts;
  await page.waitForFunction(() => Number(document.querySelector("#plot").dataset.points) >= 5, null,
    { timeout: 20000 });
  result.rowStateBeforeCancel = await page.getAttribute(row, "data-state");
  await page.waitForFunction(() => document.querySelector("#stat-jobs-rate").textContent !== "–", null,
    { timeout: 10000 });
  result.workers = await page.textContent("#stat-workers");
  result.jobsRate = await page.textContent("#stat-jobs-rate");
  await sleep(300);
  await page.screenshot({ path: screenshot, fullPage: false });
  result.screenshot = screenshot;

  // Cancel: the state becomes 'cancelled' and the curve stops growing.
  await page.click(`${row} button.cancel`);
  await page.waitForSelector(`${row}[data-state="cancelled"]`, { timeout: 15000 });
  result.finalState = await page.getAttribute(row, "data-state");
  // Steps converged before the cancellation still arrive; once the stream has said 'cancelled' none do.
  await page.waitForSelector('#plot[data-stream-state="cancelled"]', { state: "attached", timeout: 15000 });
  const atCancel = Number(await page.getAttribute("#plot", "data-points"));
  await sleep(1200);
  result.pointsAfterCancel = [atCancel, Number(await page.getAttribute("#plot", "data-points"))];
  result.ok = true;
} catch (e) {
  result.error = String(e && e.stack || e);
} finally {
  if (context) await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
process.exit(result.ok ? 0 : 1);
